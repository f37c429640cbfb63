"""Learning-rate schedules on the frame count (beyond the paper, which names one Adam lr, LTL2Action's 3e-4).

Why (docs/reactivity_log.md, "Where PPO's steps go" and "A learning rate that falls"): the choice after an ab
reading is ~3% of the action decisions, and every update blurs it in proportion to how far the update may
move the policy (a 10x smaller lr eroded the reactive clone about 3x more slowly); a rare decision's own
restoring gradient then holds it only where the two balance. With steps of size ~lr, the random part of the
updates spreads a parameter by ~lr * sqrt(n) over n updates and the systematic part moves it by ~lr * n, so
the spread left around the objective's optimum shrinks with lr: a schedule that lowers lr late lets the
early, large steps learn the walk and the later, small ones settle the rare choice. PPO anneals its lr
linearly to 0 on Atari (Schulman et al. 2017, Table 5), as CleanRL does by default.

``optim.lr_schedule`` (``S``), with ``optim.lr_anneal_start`` (``f0`` frames), ``optim.lr_anneal_frames``
(``F`` frames) and ``optim.lr_final_factor`` (``r``, in [0, 1]), scales every parameter group's own lr
(``optim.lr``, ``optim.query_lr``, ``optim.uncertain_head_lr``) by the same factor ``g(f)`` of the frames
``f`` done before the update; with ``u = clip((f - f0) / F, 0, 1)``:

==========  ===================================================
``S``       ``g(f)``
==========  ===================================================
constant    1 (the paper's; ``f0``, ``F`` and ``r`` unused)
linear      ``1 - (1 - r) u``
cosine      ``r + (1 - r) (1 + cos(pi u)) / 2``
==========  ===================================================

So ``g`` is 1 until ``f0``, reaches ``r`` at ``f0 + F`` and stays there (``F = 1``: a step cut to ``r``). The
schedule is a function of the frame count alone, so a resumed or branched run continues it where the frames are (a
run extended past ``f0 + F`` stays at ``r``), and ``F`` is its own setting rather than ``collector.total_frames``,
which a staged run raises stage by stage.
"""

from __future__ import annotations

import math

__all__ = ["LR_SCHEDULES", "lr_factor", "set_lr_factor"]

LR_SCHEDULES = ("constant", "linear", "cosine")  #: optim.lr_schedule's values


def lr_factor(frames: int, schedule: str, start: int = 0, over: int = 1, final: float = 0.1) -> float:
    """``g(frames)`` of the module docstring: the factor on every group's lr after ``frames`` frames under
    ``schedule`` (one of :data:`LR_SCHEDULES`), falling from ``start`` frames over ``over`` (> 0) frames to
    ``final`` (in [0, 1])."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr schedule {schedule!r} is unknown; choose one of {LR_SCHEDULES}")
    if schedule == "constant":
        return 1.0
    if over <= 0 or not 0.0 <= final <= 1.0:
        raise ValueError(f"a {schedule} lr schedule needs over > 0 frames and final in [0, 1], got {over}, {final}")
    u = min(max((frames - start) / over, 0.0), 1.0)
    if schedule == "linear":
        return 1.0 - (1.0 - final) * u
    return final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * u))


def set_lr_factor(optim, base_lrs: tuple[float, ...], factor: float) -> None:
    """Set each of ``optim``'s parameter groups to its base lr (``base_lrs``, one per group, in order) times
    ``factor``."""
    if len(base_lrs) != len(optim.param_groups):
        raise ValueError(f"{len(base_lrs)} base lrs for {len(optim.param_groups)} parameter groups")
    for group, base in zip(optim.param_groups, base_lrs, strict=True):
        group["lr"] = base * factor
