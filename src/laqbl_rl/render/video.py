"""Episode videos: roll a policy out in a one-env stack, draw a frame per env step, write a GIF or MP4.

A frame (uint8 ``[H, W, 3]``, the same size all video long) is the scene on the left and the side panel
(:mod:`laqbl_rl.render.panel`) on the right. The scene: a banner with the step's event (a red ``QUERY``
with the detector's reading when the detector reached the belief), then for the grid the 7x7 map
(:func:`~laqbl_rl.render.draw.draw_grid`: the propositions, the agent, its trail, the ab cells' true event
in their corner) and for the pipe the hand camera's image (the ``observation`` key, uint8 ``[3, 60, 80]``,
enlarged 4x) above the 6x4 map of viewpoints.

What the panel shows comes from the tensordict the stack writes (:mod:`laqbl_rl.keys`): the belief's
formulas are decoded from ``belief_tokens`` / ``belief_parents`` / ``belief_edge_types``
(:func:`laqbl_rl.graphs.decode`, the inverse of the encoding :class:`~laqbl_rl.transforms.BeliefProgression`
writes) with their ``belief_weights`` over the ``belief_mask`` slots; the task is the belief at reset
(one formula); ``detector_kind``, ``detector_output``, ``queried``, ``query_failed``, ``phase``, ``reward``
and ``success`` give the rest. Only the hidden truth psi_truth (to mark the branch that is the truth) is
read from the stack's ``BeliefProgression`` (``episodes[0].truth``), and the map from the base env
(``event_map``, ``group_truth``, ``agent_pos``).

A frame is drawn after the reset (step 0) and after every env step, so an episode of ``n`` steps has
``n + 1`` frames; the last frame of an episode is held longer (``hold_s``).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import step_mdp

from .. import keys
from ..graphs import FormulaVocabulary, decode
from ..methods import QUERY_PHASE
from ..transforms import belief_transform_of
from ..transforms.event_detector import ACCURACY, BEGINNER, EXPERT, PERFECT
from .draw import draw_grid
from .panel import PanelInfo, draw_banner, draw_panel

__all__ = ["VIDEO_SUFFIXES", "EpisodeRecorder", "Recording", "check_video_path", "record_video", "write_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")
DETECTOR_NAMES = {EXPERT: "Expert", BEGINNER: "Beginner", ACCURACY: "accuracy (0.60-1.00)", PERFECT: "perfect"}
MOVE_NAMES = ("up", "right", "down", "left", "stay")
BANNER_H, PANEL_W, GRID_CELL, CAMERA_SCALE = 32, 400, 48, 4


def check_video_path(path) -> Path:
    """The checks done before any rollout: a known suffix, an existing folder, the writer installed.
    Raises ``ValueError`` naming the fix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"--video {path}: unsupported suffix {suffix or '(none)'!r}; use .gif (or .mp4)")
    if path.is_dir():
        raise ValueError(f"--video {path} is a folder; give a file name ending in .gif or .mp4")
    if not path.parent.is_dir():
        raise ValueError(f"--video {path}: the folder {path.parent} does not exist; create it (mkdir -p "
                         f"{path.parent}) or write elsewhere")
    if importlib.util.find_spec("imageio") is None:
        raise ValueError("writing a video needs imageio: pip install -e '.[video]'")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError) as e:
            raise ValueError(f"--video {path}: writing .mp4 needs imageio's ffmpeg plugin ({e}); install it "
                             "(pip install imageio-ffmpeg) or write a .gif") from None
    return path


@dataclass
class Recording:
    """``frames``: uint8 ``[H, W, 3]`` each; ``banners``: each frame's banner text (``"start"``,
    ``"move: up"``, ``"QUERY  a 0.95  b 0.05"``, ...); ``episode_ends``: index of each episode's last frame;
    ``episodes``: per episode ``steps``, ``return``, ``success``, ``queries``, ``ab_queries`` (queries on
    an uncertain cell), ``detector``, ``task``."""

    frames: list[np.ndarray] = field(default_factory=list)
    banners: list[str] = field(default_factory=list)
    episode_ends: list[int] = field(default_factory=list)
    episodes: list[dict] = field(default_factory=list)


def _first(td, key, default=None):
    v = td.get(key, None)
    return default if v is None else v.reshape(-1)[0].item()


class EpisodeRecorder:
    """Draws the frames of a one-env stack (``env.batch_size == [1]``), grid or pipe (module docstring)."""

    def __init__(self, env, title: str = ""):
        if tuple(env.batch_size) != (1,):
            raise ValueError(f"recording needs a stack of one env (num_envs=1), got batch {tuple(env.batch_size)}")
        self.env, self.base, self.title = env, env.base_env, title
        self.props = tuple(self.base.propositions)
        self.groups = tuple(tuple(g) for g in self.base.uncertain_groups)
        self.vocab = FormulaVocabulary(self.props)
        self.belief_t = belief_transform_of(env)
        self.max_steps = int(getattr(self.base, "max_steps", 0))

    # -- reading the tensordict -----------------------------------------------------------------------
    def _branches(self, td) -> list[tuple[str, float, bool]]:
        mask = td.get(keys.BELIEF_MASK)[0]
        tokens, parents, types = (td.get(k)[0] for k in (keys.BELIEF_TOKENS, keys.BELIEF_PARENTS,
                                                         keys.BELIEF_EDGE_TYPES))
        weights = td.get(keys.BELIEF_WEIGHTS)[0].tolist()
        truth = None
        if self.belief_t is not None and self.belief_t.episodes and self.belief_t.episodes[0] is not None:
            truth = self.belief_t.episodes[0].truth
        out = []
        for s in mask.nonzero().flatten().tolist():
            f = decode(tokens[s], parents[s], types[s], self.vocab)
            out.append((str(f), float(weights[s]), f is truth))
        return out

    def _reading(self, td) -> str:
        o = td.get(keys.DETECTOR_OUTPUT)[0].tolist()
        names = (*self.props, "none")
        return "  ".join(f"{names[i]} {p:.2f}" for i, p in enumerate(o) if p > 0)

    # -- drawing --------------------------------------------------------------------------------------
    def _scene(self, td) -> np.ndarray:
        b = self.base
        agent = tuple(b.agent_pos[0].tolist())
        truth = b.group_truth[0].tolist()
        obs = td.get(keys.OBSERVATION)[0]
        if obs.dtype == torch.uint8 and obs.ndim == 3 and obs.shape[0] == 3:  # a camera image (the pipe)
            cam = obs.permute(1, 2, 0).cpu().numpy().repeat(CAMERA_SCALE, 0).repeat(CAMERA_SCALE, 1)
            w = cam.shape[1]
            cell = w // b.grid_cols
            grid = draw_grid(b.event_map[0].cpu(), self.props, self.groups, agent, self._trail, truth, cell=cell,
                             cell_height=max(24, cell * 3 // 4))
            grid = np.pad(grid, ((4, 0), (0, w - grid.shape[1]), (0, 0)), constant_values=255)
            return np.concatenate([cam, grid], 0)
        return draw_grid(b.event_map[0].cpu(), self.props, self.groups, agent, self._trail, truth, cell=GRID_CELL)

    def _frame(self, td, info: PanelInfo, banner: str, alert: bool) -> np.ndarray:
        scene = self._scene(td)
        top = draw_banner(banner, scene.shape[1], BANNER_H, alert)
        left = np.concatenate([top, scene], 0)
        panel = draw_panel(info, PANEL_W, left.shape[0])
        return np.concatenate([left, panel], 1)

    # -- the rollout ----------------------------------------------------------------------------------
    @torch.no_grad()
    def record(self, policy, episodes: int = 1, max_env_steps: int | None = None) -> Recording:
        """Run ``policy`` (td -> td) for ``episodes`` episodes, one frame per env step (module docstring)."""
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        rec = Recording()
        limit = max_env_steps or episodes * (self.max_steps or 1000) + episodes
        td = self.env.reset()
        steps = 0
        while len(rec.episodes) < episodes:
            self._trail = [tuple(self.base.agent_pos[0].tolist())]
            branches = self._branches(td)
            info = PanelInfo(self.title, 0, self.max_steps, branches[0][0] if branches else "", self._detector(td),
                             branches)
            rec.frames.append(self._frame(td, info, "start", False))
            rec.banners.append("start")
            queries, done = 0, False
            while not done:
                if steps >= limit:
                    raise RuntimeError(f"recording did not finish {episodes} episode(s) in {limit} env steps")
                td = policy(td)
                phase, action, query = _first(td, keys.PHASE), _first(td, keys.ACTION), _first(td, keys.QUERY)
                out = self.env.step(td)
                nxt = out.get("next")
                steps += 1
                self._trail.append(tuple(self.base.agent_pos[0].tolist()))
                info.step = int(_first(nxt, keys.STEP_COUNT, info.step + 1))
                info.branches = self._branches(nxt)
                info.detector = self._detector(nxt)
                info.return_so_far += float(_first(nxt, keys.REWARD, 0.0))
                info.queried = bool(_first(nxt, keys.QUERIED, False))
                failed = bool(_first(nxt, keys.QUERY_FAILED, False))
                if info.queried or failed:
                    queries += 1
                    info.reading, info.reading_step = self._reading(nxt), info.step
                    banner = "QUERY FAILED (empty cell)" if failed else "QUERY  " + info.reading
                elif phase == QUERY_PHASE:
                    banner = "query step: no query" if query == 0 else "query step"
                else:
                    banner = "move: " + MOVE_NAMES[int(action)] if action is not None else ""
                done = bool(_first(nxt, keys.DONE))
                if done:
                    info.outcome = self._outcome(nxt, failed, info.return_so_far)
                rec.frames.append(self._frame(nxt, info, banner, info.queried or failed))
                rec.banners.append(banner)
                td = step_mdp(out)
            rec.episode_ends.append(len(rec.frames) - 1)
            rec.episodes.append({"steps": info.step, "return": round(info.return_so_far, 4),
                                 "success": bool(_first(nxt, keys.SUCCESS, False)), "queries": queries,
                                 "ab_queries": int(_first(nxt, keys.UNCERTAIN_QUERY_COUNT, 0)),
                                 "detector": info.detector, "task": info.task})
            if len(rec.episodes) < episodes:
                td = self.env.reset()
        return rec

    @staticmethod
    def _detector(td) -> str:
        kind = _first(td, keys.DETECTOR_KIND)
        return "perfect (labels)" if kind is None else DETECTOR_NAMES.get(int(kind), str(kind))

    @staticmethod
    def _outcome(nxt, failed: bool, ret: float) -> str:
        if failed:
            return f"query failed: episode over, return {ret:.2f}"
        if bool(_first(nxt, keys.TERMINATED, False)):
            what = "task done" if bool(_first(nxt, keys.SUCCESS, False)) else "task failed"
            return f"{what}: return {ret:.2f}"
        return f"time limit: return {ret:.2f}"


def write_video(path, frames: list[np.ndarray], fps: float = 4.0, ends: list[int] = (), hold_s: float = 1.5) -> None:
    """Write ``frames`` (uint8 ``[H, W, 3]``, one size) as a looping GIF, or an MP4 (H.264) for ``.mp4``:
    one frame per ``1 / fps`` s, the frames ``ends`` held ``hold_s`` (an MP4 repeats them)."""
    import imageio.v3 as iio

    path = check_video_path(path)
    if not frames:
        raise ValueError("no frames to write")
    ends = set(ends)
    if path.suffix.lower() == ".gif":
        durations = [int(1000 * (hold_s if i in ends else 1 / fps)) for i in range(len(frames))]
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=durations, loop=0)
        return
    h, w = frames[0].shape[:2]
    pad = ((0, -h % 16), (0, -w % 16), (0, 0))  # H.264 wants sizes in multiples of 16
    repeat = max(1, round(hold_s * fps))
    out = [np.pad(f, pad, constant_values=255) for i, f in enumerate(frames) for _ in range(repeat if i in ends else 1)]
    iio.imwrite(path, np.stack(out), extension=".mp4", plugin="FFMPEG", fps=fps, macro_block_size=16)


def record_video(env, policy, path, episodes: int = 1, fps: float = 4.0, title: str = "",
                 seed: int | None = None) -> dict:
    """Check ``path``, record ``episodes`` episodes of ``policy`` on the one-env ``env``, write them to
    ``path``; returns ``{"video": path, "video_frames": n, "video_episodes": [...]}``. ``seed``: the policy's
    action draws (torch's generator, which a learned policy samples from; the env has its own seeds) start
    from ``torch.manual_seed(seed)`` inside ``torch.random.fork_rng()``, as ``evaluate``'s, so that the same
    command writes the same video and the caller's generator is left as it was."""
    check_video_path(path)
    with torch.random.fork_rng(devices=[], enabled=seed is not None):
        if seed is not None:
            torch.manual_seed(seed)
        rec = EpisodeRecorder(env, title).record(policy, episodes)
    write_video(path, rec.frames, fps, rec.episode_ends)
    return {"video": str(path), "video_frames": len(rec.frames), "video_episodes": rec.episodes}
