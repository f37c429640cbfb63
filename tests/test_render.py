"""Watching an agent: the gymnasium adapter's render modes, the episode recorder's frames and panel, and
``python -m laqbl_rl.evaluate --video`` (GIF / MP4 written and read back, bad paths refused up front)."""

import json
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from PIL import Image
from torchrl.envs.utils import step_mdp

import laqbl_rl.envs  # noqa: F401  (registers laqbl/Grid-v0)
from laqbl_rl import evaluate as evaluate_mod
from laqbl_rl.envs import GridLTLEnv, make_grid_env
from laqbl_rl.envs.grid import RIGHT
from laqbl_rl.policies.scripted import ScriptedPolicy
from laqbl_rl.render import EpisodeRecorder, ansi_grid, draw_grid
from laqbl_rl.render.panel import QUERY_COLOUR
from laqbl_rl.render.video import BANNER_H, GRID_CELL
from laqbl_rl.training import from_dict
from laqbl_rl.training.build import build_models
from laqbl_rl.training.checkpoint import rng_state, save_checkpoint
from laqbl_rl.training.config import to_dict
from laqbl_rl.transforms import BeliefProgression

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
CKPT = REPO / "docs" / "checkpoints" / "table1_ours_seed0.pt"


def _cell(frame, rc, cell=48, top=0):
    r, c = rc
    return frame[top + r * cell: top + (r + 1) * cell, c * cell: (c + 1) * cell]


def _move_step(env):
    """Take one move to the right (a move step), then skip the query step; returns the agent's cells."""
    before = tuple(env.unwrapped._env.base_env.agent_pos[0].tolist())
    env.step({"action": RIGHT, "query": 0})
    return before, tuple(env.unwrapped._env.base_env.agent_pos[0].tolist())


# -- the gymnasium adapter ---------------------------------------------------------------------------------
def test_rgb_array_frame_changes_where_the_agent_moves():
    env = gym.make("laqbl/Grid-v0", render_mode="rgb_array", query_failure_prob=0.0)
    env.reset(seed=3)
    f0 = env.render()
    assert f0.shape == (336, 336, 3) and f0.dtype == np.uint8
    before, after = _move_step(env)
    assert after == (before[0], (before[1] + 1) % 7)
    f1 = env.render()
    assert not np.array_equal(_cell(f0, after), _cell(f1, after))  # the agent arrived there
    assert not np.array_equal(_cell(f0, before), _cell(f1, before))  # it left (its trail remains)
    far = ((before[0] + 3) % 7, (before[1] + 3) % 7)  # a cell it never visited: unchanged
    np.testing.assert_array_equal(_cell(f0, far), _cell(f1, far))


def test_ansi_marks_the_agent_where_it_is():
    env = gym.make("laqbl/Grid-v0", render_mode="ansi", query_failure_prob=0.0)
    env.reset(seed=5)
    before, after = _move_step(env)
    lines = env.render().splitlines()
    grid = lines[:7]
    assert sum(line.count("@") for line in grid) == 1
    assert grid[after[0]][3 * after[1]] == "@"
    assert grid[before[0]][3 * before[1]] == "*"  # visited
    base = env.unwrapped._env.base_env
    truth = base.propositions[int(base.group_truth[0, 0])]
    assert f"ab = {truth} this episode" in lines[-1]


@pytest.mark.parametrize("mode", ["rgb_array", "ansi"])
def test_gymnasium_checker_passes_with_render_modes(mode):
    env = gym.make("laqbl/Grid-v0", render_mode=mode, query_failure_prob=0.0)
    check_env(env.unwrapped)  # with the render checks, including a fresh env of each declared mode
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array", "ansi"]


def test_unknown_render_mode_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"unknown render_mode 'human'.*'rgb_array', 'ansi'"):
        laqbl_rl.envs.GridGymEnv(render_mode="human")


def test_draw_grid_labels_and_ansi_agree_on_the_map():
    env = make_grid_env(1, "ours", 0)
    base = env.base_env
    em = base.event_map[0].numpy()
    text = ansi_grid(em, base.propositions, base.uncertain_groups, (3, 3))
    for r in range(7):
        for c in range(7):
            code = int(em[r, c])
            want = "." if code == -1 else "ab" if code == -2 else base.propositions[code]
            assert text.splitlines()[r][3 * c + 1: 3 * c + 3].strip() == want
    img = draw_grid(em, base.propositions, base.uncertain_groups, (3, 3), cell=20)
    assert img.shape == (140, 140, 3)


# -- the recorder ------------------------------------------------------------------------------------------
def test_recorder_panel_reads_the_belief_and_marks_queries():
    env = make_grid_env(1, "ours", 10_001, p_expert=1.0, query_failure_prob=0.0)
    recorder = EpisodeRecorder(env)
    rec = recorder.record(ScriptedPolicy(env, "through"))
    (ep,) = rec.episodes
    assert len(rec.frames) == ep["steps"] + 1 == len(rec.banners)
    assert len({f.shape for f in rec.frames}) == 1
    # the banner is red exactly on the steps where the detector reached the belief
    red = [tuple(f[BANNER_H // 2, 2]) == QUERY_COLOUR for f in rec.frames]
    assert red == [b.startswith("QUERY") for b in rec.banners]
    assert sum(red) == ep["queries"] and ep["ab_queries"] >= 1
    # the decoded belief is the transform's own, step by step
    policy, td, split = ScriptedPolicy(env, "through"), env.reset(), False
    belief_t = next(t for t in env.transform if isinstance(t, BeliefProgression))
    for _ in range(200):
        out = env.step(policy(td))
        want = {str(f): w for f, w in belief_t.episodes[0].belief.formulas().items()}
        got = {text: w for text, w, _ in recorder._branches(out["next"])}
        assert got.keys() == want.keys() and all(abs(got[k] - want[k]) < 1e-6 for k in got)
        split |= len(got) > 1
        if out["next", "done"].item():
            break
        td = step_mdp(out)
    assert split  # the ab query split the belief at least once


# -- python -m laqbl_rl.evaluate --video -------------------------------------------------------------------
def _fresh_checkpoint(path: Path, env_name: str = "grid") -> Path:
    """An untrained agent's checkpoint (built, not trained), as training writes one."""
    extra = {"render": "cache"} if env_name == "pipe" else {}
    cfg = from_dict({"env": {"name": env_name, "num_envs": 1, **extra}, "logger": {"log_dir": str(path.parent)}})
    if env_name == "pipe":
        from laqbl_rl.envs.pipe import PipeLTLEnv as Base
    else:
        Base = GridLTLEnv
    models = build_models(cfg, SimpleNamespace(base_env=SimpleNamespace(propositions=Base.propositions)))
    save_checkpoint(path, {"models": models.state_dict(), "frames": 0, "updates": 0, "optimizers": {},
                           "rng": rng_state(), "config": to_dict(cfg)})
    return path


def _video(args, capsys):
    rc = evaluate_mod.main([*map(str, args), "--json"])
    out = capsys.readouterr()
    return rc, (json.loads(out.out) if rc == 0 else None), out.err


def test_video_gif_of_an_untrained_agent_has_a_frame_per_step(tmp_path, capsys):
    ckpt = _fresh_checkpoint(tmp_path / "fresh.pt")
    gif = tmp_path / "two.gif"
    rc, summary, err = _video(["--checkpoint", ckpt, "--video", gif, "--video-episodes", 2, "--max-steps", 12],
                              capsys)
    assert rc == 0, err
    steps = [e["steps"] for e in summary["video_episodes"]]
    assert len(steps) == 2 and all(1 <= s <= 12 for s in steps)
    assert summary["video_frames"] == sum(steps) + 2
    with Image.open(gif) as im:
        assert im.n_frames == summary["video_frames"]
        assert im.size == (7 * GRID_CELL + 400, 7 * GRID_CELL + BANNER_H)


def test_video_of_the_committed_checkpoint(tmp_path, capsys):
    gif = tmp_path / "ours.gif"
    rc, summary, err = _video(["--checkpoint", CKPT, "--video", gif, "--p-expert", 1.0, "--seed", 10_001], capsys)
    assert rc == 0, err
    (ep,) = summary["video_episodes"]
    assert ep["detector"] == "Expert" and summary["p_expert"] == 1.0
    assert len(iio.imread(gif, index=None)) == summary["video_frames"] == ep["steps"] + 1


def test_video_mp4_is_written_and_read_back(tmp_path, capsys):
    mp4 = tmp_path / "walk.mp4"
    rc, summary, err = _video(["--policy", "scripted:reactive", "--video", mp4, "--max-steps", 6,
                               "--video-fps", 2], capsys)
    assert rc == 0, err
    frames = iio.imread(mp4, plugin="FFMPEG")
    hold = 3  # the last frame is held 1.5 s at 2 fps: 2 repeats more
    assert len(frames) == summary["video_frames"] + hold - 1
    assert frames.shape[1] % 16 == 0 and frames.shape[2] % 16 == 0


@pytest.mark.parametrize("name, message", [
    ("missing/folder/v.gif", "does not exist; create it"),
    ("v.avi", "unsupported suffix '.avi'; use .gif"),
    ("v", "unsupported suffix '(none)'"),
])
def test_bad_video_path_is_refused_before_any_rollout(tmp_path, capsys, monkeypatch, name, message):
    def no_env(*a, **k):
        raise AssertionError("an env was built before the --video path was checked")

    monkeypatch.setattr(evaluate_mod, "make_env", no_env)
    rc, _, err = _video(["--policy", "scripted:reactive", "--video", tmp_path / name], capsys)
    assert rc == 2 and message in err
    # and with a checkpoint that does not exist: the video path is what gets reported
    rc, _, err = _video(["--checkpoint", tmp_path / "none.pt", "--video", tmp_path / name], capsys)
    assert rc == 2 and message in err and "checkpoint" not in err


def test_mp4_without_the_ffmpeg_plugin_says_what_to_do(tmp_path, capsys, monkeypatch):
    import imageio_ffmpeg

    def missing():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    rc, _, err = _video(["--policy", "scripted:reactive", "--video", tmp_path / "v.mp4"], capsys)
    assert rc == 2 and "pip install imageio-ffmpeg" in err and "write a .gif" in err


def test_video_of_a_pipe_checkpoint_shows_the_hand_camera(tmp_path, capsys, monkeypatch):
    """A pipe checkpoint's video: the camera image (4x) is the frame's top left, under the banner."""
    from laqbl_rl.render import video as video_mod

    ckpt = _fresh_checkpoint(tmp_path / "pipe.pt", "pipe")
    seen = []
    scene = video_mod.EpisodeRecorder._scene

    def keep(self, td):
        seen.append(td["observation"][0].permute(1, 2, 0).numpy().copy())
        return scene(self, td)

    monkeypatch.setattr(video_mod.EpisodeRecorder, "_scene", keep)
    gif = tmp_path / "pipe.gif"
    rc, summary, err = _video(["--checkpoint", ckpt, "--video", gif, "--max-steps", 4], capsys)
    assert rc == 0, err
    frames = iio.imread(gif, index=None)
    assert len(frames) == summary["video_frames"] == len(seen)
    cam = frames[-1][BANNER_H: BANNER_H + 240, :320].astype(int)
    want = seen[-1].repeat(4, 0).repeat(4, 1).astype(int)
    assert np.abs(cam - want).mean() < 8  # the GIF's palette quantises colours a little


def test_record_video_seeds_the_draws_and_leaves_the_callers_generator(tmp_path):
    """Same seed, same episodes (the draws of a sampling policy start from the seed); torch's global generator
    is as the caller left it."""
    from laqbl_rl.render import record_video

    def episodes(name):
        env = make_grid_env(1, "ours", 4, query_failure_prob=0.0, max_steps=12)
        out = record_video(env, lambda td: env.rand_action(td), tmp_path / f"{name}.gif", episodes=2, seed=7)
        return out["video_episodes"]

    torch.manual_seed(123)
    before = torch.get_rng_state()
    first, second = episodes("a"), episodes("b")
    assert torch.equal(torch.get_rng_state(), before)
    assert first == second and len(first) == 2
