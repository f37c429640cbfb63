"""The learned detector's data: the pipe scene's hand camera over the gauge cell, rendered with
perturbations of the scene (this module), to which training adds per-capture image perturbations
(:class:`~laqbl_rl.transforms.cnn_detector.CaptureModel`).

:func:`render_gauge_images` draws per image, uniformly in the ranges of :class:`ScenePerturbation`:

================  ===================================================================================
``offset_m``      the camera's offset from the cell's viewpoint, vertical and horizontal (m; a cell is
                  0.11 m, the view ~0.19 x 0.14 m, so 0.02 m is ~9 px)
``depth_m``       towards the panel (m; the camera is 0.18 m away): zoom in / out
``tilt_deg``      pan and tilt of the camera (degrees)
``roll_deg``      roll about the optical axis (degrees)
``ambient``,      gains on the scene's ambient light and its two directional lights (key, fill)
``key``, ``fill``
``tint``          a per-channel colour gain in [1 - tint, 1 + tint] on every light (colour temperature)
``normal_deg``,   the needle's angle (clockwise from up) within the green zone (the dial's -135..30) for a
``abnormal_deg``  normal reading, within the red zone (60..135) for an abnormal one; the env itself
                  draws -40 and 115
================  ===================================================================================

Labels are balanced (class 0 normal, 1 abnormal, shuffled). One seed per split: train / val / test
never share a draw. Images are uint8 [n, 3, 60, 80] (the env's observation), cached by
:func:`load_or_render` as plain tensors under ``runs/`` (gitignored). The scene is the process's shared
pipe scene (:mod:`laqbl_rl.envs.pipe_render`), restored after rendering (camera, lights, needle).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

__all__ = ["CLASSES", "PARAM_NAMES", "ScenePerturbation", "load_or_render", "render_gauge_images"]

CLASSES = ("normal", "abnormal")  #: the logits' order: the pipe env's uncertain group
PARAM_NAMES = ("offset_v_m", "offset_h_m", "depth_m", "tilt_deg", "pan_deg", "roll_deg", "ambient", "key", "fill",
               "needle_deg")


@dataclass(frozen=True)
class ScenePerturbation:
    offset_m: float = 0.02
    depth_m: tuple[float, float] = (-0.015, 0.02)
    tilt_deg: float = 3.0
    roll_deg: float = 8.0
    ambient: tuple[float, float] = (0.4, 1.3)
    key: tuple[float, float] = (0.3, 1.4)
    fill: tuple[float, float] = (0.3, 1.5)
    tint: float = 0.1
    normal_deg: tuple[float, float] = (-120.0, 15.0)
    abnormal_deg: tuple[float, float] = (70.0, 130.0)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def key_hash(self) -> str:
        return hashlib.sha1(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:10]


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _axis_quat(axis: int, deg: float):
    h = math.radians(deg) / 2
    q = [math.cos(h), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(h)
    return tuple(q)


def render_gauge_images(n: int, seed: int, perturbation: ScenePerturbation = ScenePerturbation(),
                        scene=None) -> dict:
    """``{"images": uint8 [n, 3, 60, 80], "labels": int64 [n], "params": float32 [n, 10]}``
    (``params`` columns: :data:`PARAM_NAMES`), the gauge cell seen with scene perturbations."""
    import sapien

    from ..envs import pipe_render, pipe_scene

    if scene is None:
        scene = pipe_render._shared_scene({})
    pz = perturbation
    rng = np.random.default_rng(seed)
    labels = rng.permutation(np.arange(n) % 2)
    cam = scene.scene.sensors["hand_camera"].camera
    rs = scene.scene.sub_scenes[0].render_system
    lights = list(rs.lights)
    base_colours = [np.asarray(light.color, dtype=np.float64) for light in lights]
    base_ambient = np.asarray(rs.ambient_light, dtype=np.float64)
    base_cell, base_abnormal = scene.cell, scene.gauge_abnormal
    dial_y, dial_z = scene._dial_centre()
    images = np.empty((n, 60, 80, 3), dtype=np.uint8)
    params = np.empty((n, len(PARAM_NAMES)), dtype=np.float32)
    u = lambda lo, hi: float(rng.uniform(lo, hi))
    try:
        scene.move_to_cell(*pipe_scene.GAUGE_CELL)
        for i in range(n):
            dv, dh = u(-pz.offset_m, pz.offset_m), u(-pz.offset_m, pz.offset_m)
            dd = u(*pz.depth_m)
            tilt, pan, roll = u(-pz.tilt_deg, pz.tilt_deg), u(-pz.tilt_deg, pz.tilt_deg), u(-pz.roll_deg, pz.roll_deg)
            # the camera frame (SAPIEN): x forward, y left, z up; its mount frame: x up, y sideways, z forward
            q = pipe_scene.HAND_QUAT
            for axis, deg in ((0, roll), (1, tilt), (2, pan)):
                q = _quat_mul(q, _axis_quat(axis, deg))
            cam.set_local_pose(sapien.Pose(p=[dv, dh, dd], q=list(q)))
            tint = rng.uniform(1 - pz.tint, 1 + pz.tint, size=3)
            amb, key, fill = u(*pz.ambient), u(*pz.key), u(*pz.fill)
            rs.ambient_light = (base_ambient * amb * tint).tolist()
            for k, (light, colour) in enumerate(zip(lights, base_colours)):
                light.color = (colour * (key if k == 0 else fill) * tint).tolist()
            deg = u(*(pz.abnormal_deg if labels[i] else pz.normal_deg))
            scene.needle.set_pose(sapien.Pose(p=[scene._needle_x, dial_y, dial_z], q=list(pipe_scene._rot_x(deg))))
            images[i] = scene.render_hand_camera()
            params[i] = (dv, dh, dd, tilt, pan, roll, amb, key, fill, deg)
    finally:
        cam.set_local_pose(sapien.Pose(p=[0.0, 0.0, 0.0], q=list(pipe_scene.HAND_QUAT)))
        rs.ambient_light = base_ambient.tolist()
        for light, colour in zip(lights, base_colours):
            light.color = colour.tolist()
        scene.set_gauge(base_abnormal)
        scene.move_to_cell(*base_cell)
    return {"images": torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(),
            "labels": torch.from_numpy(labels).long(), "params": torch.from_numpy(params)}


def load_or_render(n: int, seed: int, cache_dir: str | Path = "runs/cnn_detector/data",
                   perturbation: ScenePerturbation = ScenePerturbation(), scene=None) -> dict:
    """:func:`render_gauge_images`, cached in ``cache_dir`` by (n, seed, perturbation)."""
    path = Path(cache_dir) / f"gauge_n{n}_seed{seed}_{perturbation.key_hash()}.pt"
    if path.exists():
        return torch.load(path, weights_only=True)
    data = render_gauge_images(n, seed, perturbation, scene)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    tmp.replace(path)
    return data
