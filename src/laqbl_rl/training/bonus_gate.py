"""The bonus gate (beyond the paper; README "The bonus schedule"): the r~ schedule's clock runs only while
the agent's through is worth going through.

The bonus schedule (:func:`~laqbl_rl.belief.annealed_bonus`) anneals r~ from ``env.bonus_start`` to
``env.bonus`` over ``env.bonus_anneal_frames`` frames of training. On the whole task space the agent's
P(wrong | through) with an Expert stays near 0.5 for millions of frames (it picks one of the two uncertain
branches at chance); while it does, its through is worth less than going round, and an r~ annealed on a
fixed clock turns through into avoid before the reading is learned. With the gate the schedule's clock
advances by a batch's frames only when, pooled over the last ``window`` updates,

    P(wrong | through) = sum(wrong) / sum(through) <= threshold

where ``through`` counts the Expert episodes of a batch that queried an ab cell and went through, and
``wrong`` those of them that ended on a branch the truth did not take
(:meth:`~laqbl_rl.metrics.EpisodeMetrics.through_counts`; the logged ``train/expert/wrong_after_through``
is the same ratio per batch). Fewer than ``min_through`` such episodes in the window: the gate is shut
(no evidence yet). The clock pauses again if the rate rises above the threshold.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["BonusGate"]


class BonusGate:
    """The gated clock of the bonus schedule.

    Args:
        threshold: the largest pooled P(wrong | through) at which the clock runs, in [0, 1].
        window: updates pooled (>= 1).
        min_through: through episodes the window needs before the gate can open (>= 1).
        clock: frames already on the clock (a resumed run's; see :meth:`state_dict`).

    Each update: ``gate.update(through, wrong, frames)`` with the batch's counts and size; ``gate.clock`` is
    then the frame count to anneal r~ at.
    """

    def __init__(self, threshold: float, window: int = 50, min_through: int = 20, clock: int = 0):
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold is a probability (the largest P(wrong | through) at which r~ anneals): it "
                             f"must be in [0, 1], got {threshold}")
        if window < 1 or min_through < 1:
            raise ValueError(f"window and min_through must be >= 1, got window={window}, min_through={min_through}")
        self.threshold, self.window, self.min_through = float(threshold), int(window), int(min_through)
        self.clock = int(clock)
        self._counts: deque[tuple[int, int]] = deque(maxlen=self.window)

    @property
    def rate(self) -> float:
        """The pooled P(wrong | through) of the window (NaN without through episodes)."""
        through = sum(t for t, _ in self._counts)
        return sum(w for _, w in self._counts) / through if through else math.nan

    @property
    def is_open(self) -> bool:
        through = sum(t for t, _ in self._counts)
        return through >= self.min_through and self.rate <= self.threshold

    def update(self, through: int, wrong: int, frames: int) -> bool:
        """Add one update's counts; advance the clock by ``frames`` if the gate is then open. Returns
        whether it was."""
        if not 0 <= wrong <= through or frames < 0:
            raise ValueError(f"need 0 <= wrong <= through and frames >= 0, got through={through}, wrong={wrong}, "
                             f"frames={frames}")
        self._counts.append((int(through), int(wrong)))
        opened = self.is_open
        if opened:
            self.clock += int(frames)
        return opened

    def state_dict(self) -> dict:
        return {"clock": self.clock, "counts": [list(c) for c in self._counts]}

    def load_state_dict(self, state: dict) -> None:
        self.clock = int(state["clock"])
        self._counts.clear()
        self._counts.extend((int(t), int(w)) for t, w in state["counts"])
