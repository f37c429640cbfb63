"""Renderers of the pipe env: (flat cell, gauge abnormal) pairs -> the hand camera's uint8 images.

* :func:`make_renderer`: in this process with the process's shared ManiSkill scene (one per scene
  kwargs: its start-up costs seconds), or spread over a pool of spawned worker processes, each holding
  one scene (ManiSkill's CPU backend runs one env per process);
* :func:`render_cell_table`: every cell's image, gauge normal and abnormal, rendered once per process
  (memoised): the ``render="cache"`` mode of :class:`~laqbl_rl.envs.pipe.PipeLTLEnv`.

Imports ``mani_skill`` (:mod:`laqbl_rl.envs.pipe_scene`) only when a scene is made.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import traceback
from collections.abc import Sequence

import numpy as np
import torch

from .pipe_layout import GRID_COLS, IMAGE_HEIGHT, IMAGE_WIDTH, N_CELLS
from .vulkan import VulkanDriverError, default_render_backend

__all__ = ["make_renderer", "render_cell_table"]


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


def make_renderer(num_workers: int, scene_kwargs: dict):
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
        renderer = make_renderer(num_workers, scene_kwargs)
        try:
            images = renderer.render(cells, abnormal)
        finally:
            renderer.close()
        table = torch.from_numpy(images).permute(0, 3, 1, 2).contiguous()
        _CELL_TABLES[key] = table.view(2, N_CELLS, 3, IMAGE_HEIGHT, IMAGE_WIDTH)
    return _CELL_TABLES[key]
