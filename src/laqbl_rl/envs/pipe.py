"""The piping-inspection task of the LAQBL paper (Section VI.C) as a batched TorchRL environment.

The discrete MDP (positions on the 6x4 grid of viewpoints, labels, step counts) is batched tensor code
here, like :mod:`laqbl_rl.envs.grid`; only the observation, the hand camera's image, needs SAPIEN: the
ManiSkill3 scene of :mod:`laqbl_rl.envs.pipe_scene` (a Panda with a camera on its hand in front of a
pipe panel). This module imports ``mani_skill`` only when an env renders (``pip install -e '.[pipe]'``
and a Vulkan driver: ``make setup-pipe``).
"""

from __future__ import annotations

import multiprocessing as mp
import numbers
import shutil
import subprocess
import threading
import traceback
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from laqbl_rl.keys import ACTION, DONE, LABELS, OBSERVATION, REWARD, STEP_COUNT, TERMINATED, TRUNCATED

from .cells import CellMoves
from .grid import AB_CELL, EMPTY, MOVES

__all__ = [
    "EVENTS",
    "EVENT_LAYOUT",
    "GAUGE_CELL",
    "GRID_COLS",
    "GRID_ROWS",
    "IMAGE_HEIGHT",
    "IMAGE_WIDTH",
    "RENDER_MODES",
    "START_CELL",
    "PipeLTLEnv",
    "VulkanDriverError",
    "check_vulkan",
    "default_render_backend",
    "render_cell_table",
    "vulkan_fix_message",
]

# -- the fixed layout (shared with pipe_scene.py, which draws it) ------------------------------------------
GRID_ROWS, GRID_COLS = 4, 6  #: the 6x4 grid of viewpoints: 4 rows, 6 columns
N_CELLS = GRID_ROWS * GRID_COLS
IMAGE_HEIGHT, IMAGE_WIDTH = 60, 80  #: the hand camera's RGB image (the paper's 80x60)
#: the 10 event propositions (pipe joints, valves, ...), in the order of ``PipeLTLEnv.propositions[2:]``
EVENTS = ("elbow", "tee", "cross", "flange", "valve", "coupling", "reducer", "cap", "union", "drain")
#: (row, col) of each event. The map (G gauge, S start, . empty cell; row 0 is the top of the panel and
#: column 0 its left as the camera sees it):
#:
#:     row 0:  elbow  .         tee  .      flange  .
#:     row 1:  .      .         G    .      drain   .
#:     row 2:  cross  coupling  S    valve  .       reducer
#:     row 3:  .      .         cap  .      union   .
EVENT_LAYOUT = {
    "elbow": (0, 0), "tee": (0, 2), "flange": (0, 4),
    "drain": (1, 4),
    "cross": (2, 0), "coupling": (2, 1), "valve": (2, 3), "reducer": (2, 5),
    "cap": (3, 2), "union": (3, 4),
}
GAUGE_CELL = (1, 2)  #: the gauge ("meter"), the uncertain cell: normal or abnormal, drawn per episode
START_CELL = (2, 2)  #: every episode starts here: an empty cell (a pipe runs through it) below the gauge
RENDER_MODES = ("live", "cache")
UP, RIGHT, DOWN, LEFT, STAY = range(5)


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


# -- Vulkan ----------------------------------------------------------------------------------------------
class VulkanDriverError(RuntimeError):
    """No Vulkan driver that SAPIEN can render with (none installed, or Mesa's lavapipe older than 24)."""


INSTALL_COMMAND = "apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools"


def vulkan_fix_message(detail: str = "") -> str:
    """The error text: what is wrong and the fix (scripts/install_vulkan.sh, i.e. the backports install)."""
    return (
        "SAPIEN (ManiSkill3's renderer) found no usable Vulkan driver"
        + (f" ({detail})" if detail else "")
        + ". Without a GPU it needs Mesa's lavapipe (llvmpipe) Vulkan driver, version 24 or newer; Debian "
        "bookworm's own mesa-vulkan-drivers (22.3) is too old (ErrorFeatureNotPresent) and no driver at all "
        "gives ErrorIncompatibleDriver. Fix, as root: `bash scripts/install_vulkan.sh` (or `make setup-pipe`), "
        "which adds the bookworm-backports apt source (deb822: Suites: bookworm-backports, the URIs and "
        f"Signed-By of debian.sources) and runs `apt-get update && {INSTALL_COMMAND}`. "
        "With an NVIDIA GPU, install the NVIDIA driver instead (it brings its own Vulkan driver). "
        "`vulkaninfo --summary` then lists the device."
    )


def vulkaninfo_summary() -> str:
    """The device lines of ``vulkaninfo --summary`` ('' when vulkaninfo is missing or finds no device)."""
    exe = shutil.which("vulkaninfo")
    if exe is None:
        return ""
    try:
        out = subprocess.run([exe, "--summary"], check=False, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    keep = ("deviceName", "driverInfo", "apiVersion")
    return "; ".join(ln.strip() for ln in out.stdout.splitlines() if any(k in ln for k in keep))


def _probe_render_system(device: str) -> None:
    """Create one SAPIEN RenderSystem: this is where a missing or too old driver fails (RuntimeError)."""
    import sapien

    sapien.render.RenderSystem(sapien.Device(device))


_DRIVER_ERRORS = ("ErrorIncompatibleDriver", "ErrorFeatureNotPresent", "ErrorInitializationFailed",
                  "ErrorExtensionNotPresent", "ErrorLayerNotPresent", "rendering device", "Vulkan", "vk::")
_vulkan_ok: set = set()


def is_driver_error(message: str) -> bool:
    return any(k in message for k in _DRIVER_ERRORS)


def check_vulkan(device: str = "cpu") -> None:
    """Raise :class:`VulkanDriverError`, naming the fix, unless SAPIEN can render on ``device``.

    Probes by creating a SAPIEN RenderSystem (~0.1 s; once per process and device) and turns its
    failures (``vk::createInstanceUnique: ErrorIncompatibleDriver`` without a driver,
    ``vk::PhysicalDevice::createDeviceUnique: ErrorFeatureNotPresent`` with Mesa < 24, "failed to find a
    rendering device") into :func:`vulkan_fix_message`, with ``vulkaninfo --summary``'s device lines.
    """
    if device in _vulkan_ok:
        return
    try:
        _probe_render_system(device)
    except RuntimeError as e:
        if not is_driver_error(str(e)):
            raise
        info = vulkaninfo_summary() or "no device, or vulkaninfo (vulkan-tools) not installed"
        raise VulkanDriverError(vulkan_fix_message(f"SAPIEN: {e}; vulkaninfo: {info}")) from None
    _vulkan_ok.add(device)


def default_render_backend() -> str:
    """ManiSkill's ``render_backend`` for the scene: ``"cpu"`` (lavapipe) when SAPIEN can render there, else
    ``"gpu"`` when an NVIDIA Vulkan driver can (a GPU machine without lavapipe; untested here), else the
    CPU check's :class:`VulkanDriverError`."""
    try:
        check_vulkan("cpu")
        return "cpu"
    except VulkanDriverError as cpu_error:
        try:
            check_vulkan("cuda")
        except Exception:  # noqa: BLE001 - no CUDA device either: report the CPU driver's problem
            raise cpu_error from None
        return "gpu"


def _resolve(scene_kwargs: dict | None) -> dict:
    """The scene's kwargs with the render backend chosen (checks the Vulkan driver)."""
    kwargs = dict(scene_kwargs or {})
    if "render_backend" not in kwargs:
        kwargs["render_backend"] = default_render_backend()
    return kwargs


def _import_scene():
    try:
        from . import pipe_scene
    except ImportError as e:
        raise ImportError(
            f"the pipe env renders with ManiSkill3/SAPIEN, which could not be imported ({e}); install the "
            "extra: `.venv/bin/pip install -e '.[pipe]'` (mani-skill==3.0.1, sapien==3.0.3), or `make setup-pipe`"
        ) from e
    return pipe_scene


# -- renderers: (flat cell, gauge abnormal) pairs -> uint8 images [n, 3, 60, 80] ------------------------------
_SHARED_SCENES: dict = {}
_SCENE_LOCK = threading.Lock()


def _shared_scene(scene_kwargs: dict):
    """This process's ManiSkill scene (one per kwargs): start-up costs seconds, so every env shares it."""
    scene_kwargs = _resolve(scene_kwargs)
    key = tuple(sorted(scene_kwargs.items()))
    with _SCENE_LOCK:
        if key not in _SHARED_SCENES:
            scene = _import_scene().make_scene(**scene_kwargs)
            scene.render_hand_camera()  # compiles the shaders now (seconds on lavapipe), not at the first step
            _SHARED_SCENES[key] = scene
        return _SHARED_SCENES[key]


def _render_with(scene, cells: Sequence[int], abnormal: Sequence[bool]) -> np.ndarray:
    out = np.empty((len(cells), IMAGE_HEIGHT, IMAGE_WIDTH, 3), dtype=np.uint8)
    for k, (cell, ab) in enumerate(zip(cells, abnormal)):
        if bool(ab) != scene.gauge_abnormal:
            scene.set_gauge(bool(ab))
        scene.move_to_cell(*divmod(int(cell), GRID_COLS))
        out[k] = scene.render_hand_camera()
    return out


class _LocalRenderer:
    """Renders in this process with the shared scene."""

    def __init__(self, scene_kwargs: dict):
        self.scene = _shared_scene(scene_kwargs)

    def render(self, cells, abnormal) -> np.ndarray:
        return _render_with(self.scene, cells, abnormal)

    def close(self) -> None:
        pass  # the scene is shared by the process's envs


def _worker_main(conn, scene_kwargs: dict) -> None:
    """A render worker: one ManiSkill scene; answers ("render", cells, abnormal) with images [n, 60, 80, 3]."""
    try:
        torch.set_num_threads(1)
        scene = _import_scene().make_scene(**_resolve(scene_kwargs))
        scene.render_hand_camera()
        conn.send(("ready",))
    except BaseException as e:  # noqa: BLE001 - every failure goes back to the parent
        conn.send(("error", type(e).__name__, str(e), traceback.format_exc()))
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if msg[0] == "close":
            return
        try:
            conn.send(("ok", _render_with(scene, msg[1], msg[2])))
        except BaseException as e:  # noqa: BLE001
            conn.send(("error", type(e).__name__, str(e), traceback.format_exc()))


def _raise_worker_error(msg) -> None:
    _, name, text, tb = msg
    if name == "VulkanDriverError":
        raise VulkanDriverError(text)
    if name in ("ImportError", "ModuleNotFoundError"):
        raise ImportError(text)
    raise RuntimeError(f"pipe render worker failed: {name}: {text}\n--- worker traceback ---\n{tb}")


class _WorkerPool:
    """N spawned processes, each holding one ManiSkill scene (the CPU backend runs one env per process).

    A render request is split evenly over the workers (any worker can render any env: the scene is
    static, and every render sets the cell and the gauge). Workers are daemons: they end with the parent.
    """

    def __init__(self, num_workers: int, scene_kwargs: dict, start_timeout: float = 900.0):
        scene_kwargs = _resolve(scene_kwargs)  # fails here, clearly, before spawning anything
        ctx = mp.get_context("spawn")
        self.conns, self.procs = [], []
        try:
            for i in range(num_workers):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker_main, args=(child, scene_kwargs), daemon=True,
                                   name=f"laqbl-pipe-render-{i}")
                proc.start()
                child.close()
                self.conns.append(parent)
                self.procs.append(proc)
            for conn, proc in zip(self.conns, self.procs):
                if not conn.poll(start_timeout):
                    raise RuntimeError(f"pipe render worker {proc.name} did not start in {start_timeout:.0f} s")
                msg = self._recv(conn, proc)
                if msg[0] == "error":
                    _raise_worker_error(msg)
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _recv(conn, proc):
        try:
            return conn.recv()
        except EOFError:
            raise RuntimeError(f"pipe render worker {proc.name} died (exit code {proc.exitcode})") from None

    def render(self, cells, abnormal) -> np.ndarray:
        cells, abnormal = np.asarray(cells), np.asarray(abnormal)
        chunks = [c for c in np.array_split(np.arange(len(cells)), len(self.conns)) if len(c)]
        for k, idx in enumerate(chunks):
            self.conns[k].send(("render", cells[idx].tolist(), abnormal[idx].tolist()))
        parts = []
        for k in range(len(chunks)):
            msg = self._recv(self.conns[k], self.procs[k])
            if msg[0] == "error":
                _raise_worker_error(msg)
            parts.append(msg[1])
        return np.concatenate(parts) if parts else np.empty((0, IMAGE_HEIGHT, IMAGE_WIDTH, 3), np.uint8)

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.send(("close",))
            except (OSError, BrokenPipeError):
                pass
        for proc in self.procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5)
        for conn in self.conns:
            conn.close()
        self.conns, self.procs = [], []


def _make_renderer(num_workers: int, scene_kwargs: dict):
    return _LocalRenderer(scene_kwargs) if num_workers == 0 else _WorkerPool(num_workers, scene_kwargs)


_CELL_TABLES: dict = {}


def render_cell_table(num_workers: int = 0, scene_kwargs: dict | None = None) -> torch.Tensor:
    """uint8 [2, 24, 3, 60, 80]: the hand camera's image of every cell (flat index ``row * 6 + col``),
    gauge normal (index 0) and abnormal (index 1). Rendered once per process (memoised), with the
    in-process scene (``num_workers=0``) or spread over worker processes that end afterwards.
    """
    scene_kwargs = _resolve(scene_kwargs)
    key = tuple(sorted(scene_kwargs.items()))
    if key not in _CELL_TABLES:
        cells = [c for _ in range(2) for c in range(N_CELLS)]
        abnormal = [g == 1 for g in range(2) for _ in range(N_CELLS)]
        renderer = _make_renderer(num_workers, scene_kwargs)
        try:
            images = renderer.render(cells, abnormal)
        finally:
            renderer.close()
        table = torch.from_numpy(images).permute(0, 3, 1, 2).contiguous()
        _CELL_TABLES[key] = table.view(2, N_CELLS, 3, IMAGE_HEIGHT, IMAGE_WIDTH)
    return _CELL_TABLES[key]


# -- the TorchRL env -------------------------------------------------------------------------------------------
class PipeLTLEnv(CellMoves, EnvBase):
    """Piping inspection by a robot arm's hand camera on a 6x4 grid of viewpoints (paper Section VI.C).

    A Panda moves a camera mounted on its hand (``panda_hand_tcp``) over the centres of the 24 cells of
    a 6x4 grid in front of a panel with pipes; 10 cells hold an event (the pipe joints and fittings of
    :data:`EVENTS`), one cell holds the gauge, whose reading (``normal`` / ``abnormal``) is drawn per
    episode (probability 1/2 each), and 13 are empty (:data:`EVENT_LAYOUT`; fixed, unlike the grid's
    random maps, as in the paper: "10 propositions are fixed on the grid"). The interface is the grid
    env's (:class:`~laqbl_rl.envs.grid.GridLTLEnv`), so the same transforms, task samplers and scripted
    policies run on it; the gauge plays the grid's ``ab`` cell.

    =============================  =======================================================================
    Observation (``observation``)  uint8 ``[B, 3, 60, 80]``: the hand camera's RGB image (channels first)
                                   at the agent's cell. The gauge cell's image shows the needle in the
                                   green (normal) or red (abnormal) zone: the true event is visible to
                                   the policy's CNN, unlike the grid's image (the paper's task does the
                                   same: the observation is the camera image).
    Labels (``labels``)            bool ``[B, 12]``: L(s), the propositions true at the agent's cell
                                   (after reset: the start cell, empty). At most one; the gauge cell
                                   gives the episode's reading, ``normal`` or ``abnormal``.
    Step count (``step_count``)    int64 ``[B, 1]``: env steps taken this episode (every step counts).
    Action (``action``)            int64 ``[B]``, ``Categorical(5)``: 0 up, 1 right, 2 down, 3 left, 4 stay
                                   (for query steps; the policies choose among the 4 moves).
    Transition                     Deterministic. Borders are walls: a move off the grid stays in place
                                   (``toroidal = False``: an arm cannot wrap round).
    Reward (``reward``)            float32 ``[B, 1]``, always 0 (transforms add the task's reward).
    Termination                    ``terminated`` is always False in the base env (transforms end episodes).
    Truncation                     ``truncated`` = ``done`` = True when ``step_count`` reaches ``max_steps``
                                   (default 200).
    Options                        ``num_envs`` (B), ``seed``, ``max_steps``, ``device``, ``render``
                                   (``"live"`` | ``"cache"``, below), ``num_workers`` (render processes
                                   for ``"live"``; 0 renders in this process), ``map_seed`` (accepted for
                                   the grid's interface; the layout is fixed, so it changes nothing).
    =============================  =======================================================================

    **Rendering.** ``render="live"`` (default) runs the real pipeline at every step: for each env that
    stepped, the arm is moved to its cell (joint positions from IK solved once per cell), the gauge
    needle set to its episode's reading, and the hand camera rendered (robot links hidden: the camera
    never sees them). With ``num_workers=0`` one ManiSkill scene in this process renders the B envs one
    after another (it is shared by every env of the process); with ``num_workers=N > 0`` the renders are
    spread over N spawned worker processes, each holding one ManiSkill scene (ManiSkill's CPU backend
    runs one env per process; scripts that create such an env need an ``if __name__ == "__main__":``
    guard). ``render="cache"`` renders the 24 cells x 2 gauge readings once at start-up (per process,
    memoised: :func:`render_cell_table`) and then looks the images up. This is exact, not an
    approximation: the scene is static and a viewpoint is fully set by ``set_qpos``, so an image is a
    function of (cell, reading) alone (tests/test_pipe_env.py checks cached == live images).

    **State** for scripted policies, transforms and tests, as in the grid env: :attr:`event_map` (int64
    ``[B, 4, 6]``: the proposition index 2..11 of each event cell, ``EMPTY = -1``, ``AB_CELL = -2`` at the
    gauge), :attr:`agent_pos` (int64 ``[B, 2]``, (row, col)), :attr:`group_truth` (int64 ``[B, 1]``: 0 =
    normal or 1 = abnormal this episode). New tensors replace them when they change.

    **Batching.** ``batch_size = [num_envs]``; ``_reset`` honours a ``"_reset"`` mask and ``_step`` a
    ``"_step"`` mask (unmasked envs neither move, count nor re-render). It counts steps itself: do not add
    TorchRL's ``StepCounter``. Call :meth:`close` to end worker processes (they are daemons, and end with
    this process anyway).
    """

    propositions = ("normal", "abnormal") + EVENTS
    uncertain_groups = (("normal", "abnormal"),)
    toroidal = False  #: borders are walls
    grid_cols = GRID_COLS

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = 0,
        max_steps: int = 200,
        device: torch.device | str = "cpu",
        render: str = "live",
        num_workers: int = 0,
        map_seed: int | None = None,
        scene_kwargs: dict | None = None,
    ) -> None:
        if not _is_int(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not _is_int(max_steps) or max_steps < 1:
            raise ValueError(f"max_steps must be an int >= 1, got {max_steps!r}")
        if seed is not None and not _is_int(seed):
            raise TypeError(f"seed must be an int or None, got {seed!r}")
        if map_seed is not None and not _is_int(map_seed):
            raise TypeError(f"map_seed must be an int or None, got {map_seed!r}")
        if render not in RENDER_MODES:
            raise ValueError(f"render must be one of {RENDER_MODES}, got {render!r}")
        if not _is_int(num_workers) or num_workers < 0:
            raise ValueError(f"num_workers must be an int >= 0, got {num_workers!r}")
        super().__init__(device=torch.device(device), batch_size=torch.Size([int(num_envs)]))
        self.num_envs, self.max_steps = int(num_envs), int(max_steps)
        self.render_mode, self.num_workers, self.map_seed = render, int(num_workers), map_seed
        self.scene_kwargs = dict(scene_kwargs or {})
        self._build_tables()
        self._make_specs()
        self._arange = torch.arange(self.num_envs, device=self.device)
        self._rng = torch.Generator(device="cpu")
        self._renderer = None
        self._table = None
        if render == "cache":
            self._table = render_cell_table(self.num_workers, self.scene_kwargs).to(self.device)
        else:
            self._renderer = _make_renderer(self.num_workers, self.scene_kwargs)
        self._obs = torch.zeros(self.num_envs, 3, IMAGE_HEIGHT, IMAGE_WIDTH, dtype=torch.uint8, device=self.device)
        self.set_seed(seed)

    # -- construction -------------------------------------------------------------------------------------
    def _build_tables(self) -> None:
        props = self.propositions
        layout = torch.full((GRID_ROWS, GRID_COLS), EMPTY, dtype=torch.int64)
        for name, (r, c) in EVENT_LAYOUT.items():
            layout[r, c] = props.index(name)
        layout[GAUGE_CELL] = AB_CELL
        if layout[START_CELL] != EMPTY:
            raise ValueError(f"the start cell {START_CELL} must be empty")
        self._layout = layout
        self._group_members = torch.tensor([props.index(p) for p in self.uncertain_groups[0]])
        rows, cols = torch.arange(N_CELLS) // GRID_COLS, torch.arange(N_CELLS) % GRID_COLS
        moves = torch.tensor(MOVES, dtype=torch.int64)
        nxt_rows = (rows[:, None] + moves[None, :, 0]).clamp(0, GRID_ROWS - 1)  # walls: stay in the grid
        nxt_cols = (cols[:, None] + moves[None, :, 1]).clamp(0, GRID_COLS - 1)
        self._next_cell = (nxt_rows * GRID_COLS + nxt_cols).to(self.device)  # int64 [24, 5]
        self._start_cell = START_CELL[0] * GRID_COLS + START_CELL[1]

    def _make_specs(self) -> None:
        B, P, dev = self.num_envs, len(self.propositions), self.device
        self.full_observation_spec = Composite(
            {
                OBSERVATION: Bounded(0, 255, shape=(B, 3, IMAGE_HEIGHT, IMAGE_WIDTH), dtype=torch.uint8, device=dev),
                LABELS: Binary(n=P, shape=(B, P), dtype=torch.bool, device=dev),
                STEP_COUNT: Bounded(0, self.max_steps, shape=(B, 1), dtype=torch.int64, device=dev),
            },
            shape=(B,), device=dev,
        )
        self.full_action_spec = Composite(
            {ACTION: Categorical(len(MOVES), shape=(B,), dtype=torch.int64, device=dev)}, shape=(B,), device=dev
        )
        self.full_reward_spec = Composite(
            {REWARD: Unbounded(shape=(B, 1), dtype=torch.float32, device=dev)}, shape=(B,), device=dev
        )
        self.full_done_spec = Composite(
            {key: Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev) for key in (DONE, TERMINATED, TRUNCATED)},
            shape=(B,), device=dev,
        )

    def _cell_labels_of(self, truth: torch.Tensor) -> torch.Tensor:
        """bool [n, 24, 12]: the labels at every cell given the episodes' gauge truth [n, 1]."""
        code = self._layout.flatten().to(self.device).expand(truth.shape[0], -1)
        event = torch.where(code <= AB_CELL, truth[:, :1].expand_as(code), code)
        onehot = torch.nn.functional.one_hot(event.clamp(min=0), len(self.propositions)).bool()
        return onehot & (event >= 0).unsqueeze(-1)

    def _draw_truth(self, n: int) -> torch.Tensor:
        members = self._group_members
        return members[torch.randint(len(members), (n,), generator=self._rng)].view(n, 1).to(self.device)

    # -- public state --------------------------------------------------------------------------------------
    @property
    def group_truth(self) -> torch.Tensor:
        """int64 [B, 1]: the proposition index of the gauge's reading (0 normal, 1 abnormal) this episode."""
        return self._group_truth

    @property
    def gauge_abnormal(self) -> torch.Tensor:
        """bool [B]: the gauge reads abnormal this episode."""
        return self._group_truth[:, 0] == self.propositions.index("abnormal")

    # -- images --------------------------------------------------------------------------------------------
    def _images(self, rows: torch.Tensor) -> torch.Tensor:
        """uint8 [n, 3, 60, 80]: the camera images of the envs ``rows`` (bool [B]) at their cells."""
        cells, abnormal = self._cell[rows], self.gauge_abnormal[rows]
        if self._table is not None:
            return self._table[abnormal.long(), cells]
        images = self._renderer.render(cells.tolist(), abnormal.tolist())
        return torch.from_numpy(images).permute(0, 3, 1, 2).to(self.device)

    def _update_images(self, rows: torch.Tensor) -> None:
        if bool(rows.all()):
            self._obs = self._images(rows)
        elif bool(rows.any()):
            obs = self._obs.clone()
            obs[rows] = self._images(rows)
            self._obs = obs

    # -- EnvBase -------------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.randint(0, 2**62, (), dtype=torch.int64).item())
        self._rng.manual_seed(int(seed))
        B = self.num_envs
        self.event_map = self._layout.to(self.device).expand(B, -1, -1).clone()
        self._group_truth = self._draw_truth(B)
        self._cell_labels = self._cell_labels_of(self._group_truth)
        self._cell = torch.full((B,), self._start_cell, dtype=torch.int64, device=self.device)
        self._step_count = torch.zeros(B, 1, dtype=torch.int64, device=self.device)

    def _observe(self) -> TensorDict:
        return self._cell_tensordict(self._obs)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        rows = self._reset_rows(tensordict)
        n = int(rows.sum().item())
        if n > 0:
            truth = self._group_truth.clone()
            truth[rows] = self._draw_truth(n)
            self._group_truth = truth
            cell_labels = self._cell_labels.clone()
            cell_labels[rows] = self._cell_labels_of(truth[rows])
            self._cell_labels = cell_labels
            self._cell = torch.where(rows, self._start_cell, self._cell)
            self._step_count = torch.where(rows.unsqueeze(1), 0, self._step_count)
            self._update_images(rows)
        return self._observe()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        active = self._move(tensordict)
        self._update_images(active)
        out = self._observe()
        out.set(REWARD, torch.zeros(self.num_envs, 1, dtype=torch.float32, device=self.device))
        return out

    def close(self, *, raise_if_closed: bool = True):
        renderer = self.__dict__.get("_renderer")
        if renderer is not None:
            renderer.close()
            self._renderer = None
        return super().close(raise_if_closed=raise_if_closed)
