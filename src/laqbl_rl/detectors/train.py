"""Training of the learned detector: cross-entropy on rendered gauge images, with a fresh capture draw
per image and epoch (the per-query camera perturbations the env's detector applies: per image, good
conditions or poor ones with probability 1/2 each, :class:`~laqbl_rl.transforms.cnn_detector.CaptureModel`),
AdamW, a one-cycle learning-rate schedule.

Images are uint8 [n, 3, 60, 80] (:mod:`laqbl_rl.detectors.dataset`), labels int64 [n] (0 normal, 1 abnormal).
Evaluation splits are captured once with their own seed (:func:`capture_fixed`), so their numbers do not
change between epochs or runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from ..transforms.cnn_detector import CaptureModel
from .model import GaugeCNN

Captures = tuple[CaptureModel | None, CaptureModel | None]  #: (good, poor) conditions

__all__ = ["Captures", "TrainSettings", "apply_captures", "capture_fixed", "predict_logits", "train_detector"]


@dataclass(frozen=True)
class TrainSettings:
    epochs: int = 15
    batch_size: int = 64
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0


def apply_captures(x: torch.Tensor, captures: Captures, poor: torch.Tensor, generator: torch.Generator):
    """float images [n, 3, H, W] after one draw each of ``captures[poor[i]]`` (``poor``: bool [n])."""
    x = x.clone()
    for cond, capture in enumerate(captures):
        sel = (poor == bool(cond)).nonzero().squeeze(-1)
        if capture is not None and sel.numel():
            x[sel] = capture(x[sel], generator)
    return x


def capture_fixed(images: torch.Tensor, captures: Captures, seed: int, poor: torch.Tensor | None = None):
    """``(x, poor)``: uint8 ``images`` as float [n, 3, H, W] in [0, 1] after one capture draw each (generator
    ``seed``), and which were poor (bool [n]: half of them, alternating, unless ``poor`` is given)."""
    g = torch.Generator().manual_seed(seed)
    poor = torch.arange(len(images)) % 2 == 1 if poor is None else poor
    return apply_captures(images.float() / 255.0, captures, poor, g), poor


@torch.no_grad()
def predict_logits(model: GaugeCNN, images: torch.Tensor, batch_size: int = 256, calibrated: bool = True):
    """float [n, C] logits of float images [n, 3, H, W] (eval mode; ``calibrated``: divided by T)."""
    model.eval()
    f = model if calibrated else model.uncalibrated
    return torch.cat([f(images[i: i + batch_size]) for i in range(0, len(images), batch_size)])


def train_detector(images: torch.Tensor, labels: torch.Tensor, captures: Captures,
                   settings: TrainSettings = TrainSettings(), channels=(16, 32, 32, 64), num_classes: int = 2,
                   val: tuple[torch.Tensor, torch.Tensor] | None = None,
                   log: Callable[[str], None] | None = print) -> tuple[GaugeCNN, list[dict]]:
    """Train a :class:`GaugeCNN` on uint8 ``images`` [n, 3, H, W] and ``labels`` [n] (``captures``: good and
    poor conditions, each image of a batch one or the other with probability 1/2); ``val``: (float images
    already captured, labels). Returns the model (eval mode, temperature 1) and one dict per epoch."""
    if images.dtype != torch.uint8 or images.ndim != 4 or labels.shape != images.shape[:1]:
        raise ValueError(f"images must be uint8 [n, 3, H, W] and labels [n], got {images.dtype} "
                         f"{tuple(images.shape)} and {tuple(labels.shape)}")
    torch.manual_seed(settings.seed)
    gen = torch.Generator().manual_seed(settings.seed + 1)
    model = GaugeCNN(num_classes, channels)
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    n = len(images)
    steps = settings.epochs * ((n + settings.batch_size - 1) // settings.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, settings.lr, total_steps=max(1, steps), pct_start=0.15)
    history = []
    for epoch in range(settings.epochs):
        model.train()
        order = torch.randperm(n, generator=gen)
        total, correct, loss_sum = 0, 0, 0.0
        for i in range(0, n, settings.batch_size):
            idx = order[i: i + settings.batch_size]
            poor = torch.rand(len(idx), generator=gen) < 0.5
            x = apply_captures(images[idx].float() / 255.0, captures, poor, gen)
            y = labels[idx]
            logits = model.uncalibrated(x)
            loss = torch.nn.functional.cross_entropy(logits, y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            loss_sum += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(-1) == y).sum())
            total += len(idx)
        row = {"epoch": epoch + 1, "train_loss": loss_sum / total, "train_accuracy": correct / total}
        if val is not None:
            logits = predict_logits(model, val[0], calibrated=False)
            row["val_loss"] = float(torch.nn.functional.cross_entropy(logits, val[1]))
            row["val_accuracy"] = float((logits.argmax(-1) == val[1]).float().mean())
        history.append(row)
        if log is not None:
            log("  ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    return model.eval(), history
