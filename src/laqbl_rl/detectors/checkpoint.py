"""Weights-only checkpoints of the learned detector: ``save_detector`` / ``load_detector``.

A checkpoint is plain data (``torch.load(..., weights_only=True)`` reads it; nothing is unpickled):

=================  ==========================================================================
``format``         ``"laqbl_rl/cnn_detector"``; ``version``: 1
``classes``        list[str]: the classes of the logits, in order (pipe: ``["normal", "abnormal"]``)
``channels``       list[int]: :class:`~laqbl_rl.detectors.model.GaugeCNN`'s widths
``image_shape``    [3, H, W]: the images it was trained on (pipe: [3, 60, 80])
``capture``,       dicts: the :class:`~laqbl_rl.transforms.cnn_detector.CaptureModel` of good and of
``poor_capture``   poor camera conditions it was trained with, which the env's detector applies per query
``state_dict``     the network's tensors (``temperature`` included)
``info``           dict of numbers and strings: how it was trained and measured
=================  ==========================================================================

Every way a file can be wrong raises :class:`DetectorCheckpointError` (a ``ValueError``) or
``FileNotFoundError``, naming the file and the fix.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import torch

from ..transforms.cnn_detector import CaptureModel
from .model import GaugeCNN

__all__ = ["FORMAT", "DetectorCheckpointError", "LoadedDetector", "TRAIN_HINT", "load_detector", "save_detector"]

FORMAT, VERSION = "laqbl_rl/cnn_detector", 1
TRAIN_HINT = ("train one with `.venv/bin/python scripts/train_cnn_detector.py`, or use the committed "
              "docs/checkpoints/cnn_detector.pt")
_KEYS = ("format", "version", "classes", "channels", "image_shape", "capture", "poor_capture", "state_dict", "info")


class DetectorCheckpointError(ValueError):
    """A detector checkpoint that cannot be used (the message names the file and the fix)."""


@dataclass
class LoadedDetector:
    model: GaugeCNN  #: in eval mode, on the CPU
    classes: tuple[str, ...]
    image_shape: tuple[int, int, int]
    capture: CaptureModel  #: good camera conditions
    poor_capture: CaptureModel  #: poor ones
    info: dict = field(default_factory=dict)


def save_detector(path: str | os.PathLike, model: GaugeCNN, classes, image_shape, capture: CaptureModel,
                  poor_capture: CaptureModel, info: dict | None = None) -> Path:
    """Write the checkpoint atomically (temp file + rename); returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "version": VERSION, "classes": list(classes), "channels": list(model.channels),
            "image_shape": [int(s) for s in image_shape], "capture": capture.to_dict(),
            "poor_capture": poor_capture.to_dict(),
            "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
            "info": dict(info or {})}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    os.replace(tmp, path)
    return path


def load_detector(path: str | os.PathLike) -> LoadedDetector:
    """The detector of a checkpoint written by :func:`save_detector` (errors: module docstring)."""
    if path is None or str(path) == "":
        raise DetectorCheckpointError(f"no detector checkpoint path given: {TRAIN_HINT}")
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"detector checkpoint {str(p)!r} does not exist: {TRAIN_HINT}")
    if not p.is_file():
        raise DetectorCheckpointError(f"detector checkpoint {str(p)!r} is not a file: {TRAIN_HINT}")
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - not a torch file, or one that is not plain data
        raise DetectorCheckpointError(
            f"detector checkpoint {str(p)!r} cannot be read as a weights-only torch file ({type(e).__name__}: "
            f"{str(e).splitlines()[0] if str(e) else ''}): {TRAIN_HINT}"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        what = "a training checkpoint of the RL agent" if isinstance(data, dict) and "models" in data else \
            f"not a CNN detector checkpoint (format {data.get('format') if isinstance(data, dict) else type(data)!r})"
        raise DetectorCheckpointError(f"detector checkpoint {str(p)!r} is {what}: {TRAIN_HINT}")
    missing = [k for k in _KEYS if k not in data]
    if missing or data["version"] != VERSION:
        raise DetectorCheckpointError(f"detector checkpoint {str(p)!r} lacks {missing} or has version "
                                      f"{data.get('version')!r} (expected {VERSION}): {TRAIN_HINT}")
    try:
        model = GaugeCNN(len(data["classes"]), data["channels"])
        model.load_state_dict(data["state_dict"])
        captures = CaptureModel.from_dict(data["capture"]), CaptureModel.from_dict(data["poor_capture"])
        image_shape = tuple(int(s) for s in data["image_shape"])
        if len(image_shape) != 3:
            raise ValueError(f"image_shape {image_shape} is not [3, H, W]")
    except (RuntimeError, ValueError, KeyError, TypeError) as e:
        raise DetectorCheckpointError(f"detector checkpoint {str(p)!r} is malformed ({e}): {TRAIN_HINT}") from None
    return LoadedDetector(model.eval(), tuple(data["classes"]), image_shape, *captures, dict(data["info"]))
