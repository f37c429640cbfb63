"""A scripted stand-in for the learned policies, for tests and the README's screenshot: one fixed task and a
policy that visits the gauge and queries it a given number of times.

``GaugeVisits(queries)``: from the start cell (2, 2) it moves up to the gauge (1, 2) and queries, down to the
start (no query), up again and queries, ..., ``queries`` times; then it keeps moving down and up without
querying until the episode ends (the step limit: nothing else changes the belief, whose only evidence is
the answers). The task is :data:`DEMO_TASK`, whose belief after answers O_1..O_n is computed by hand from
Eq. 2 (tests/test_inspect.py).
"""

from __future__ import annotations

import torch

from .. import keys
from ..envs.cells import DOWN, UP
from ..ltl.samplers import FixedTaskSampler
from ..methods import QUERY_PHASE

__all__ = ["DEMO_TASK", "GaugeVisits", "demo_sampler"]

#: (formula, uncertain disjunct): the gauge decides between F elbow and F tee; F(cap & F union) avoids it
DEMO_TASK = ("F (normal & F elbow) | F (abnormal & F tee) | F (cap & F union)",
             "F (normal & F elbow) | F (abnormal & F tee)")


def demo_sampler() -> FixedTaskSampler:
    return FixedTaskSampler([DEMO_TASK])


class GaugeVisits:
    """td -> td for one env (B = 1) of a ``QueryTurns`` stack: writes ``action`` and ``query`` (module docstring)."""

    def __init__(self, queries: int = 2):
        self.queries = queries
        self._moves = 0

    def __call__(self, td):
        phase = int(td.get(keys.PHASE).reshape(-1)[0])
        step = int(td.get(keys.STEP_COUNT).reshape(-1)[0])
        if step == 0:
            self._moves = 0
        if phase == QUERY_PHASE:
            visit = self._moves // 2  # 0-based index of this visit to the gauge (odd moves go up)
            query = int(self._moves % 2 == 1 and visit < self.queries)
            move = UP
        else:
            move = UP if self._moves % 2 == 0 else DOWN
            self._moves += 1
            query = 0
        td.set(keys.ACTION, torch.tensor([move]))
        td.set(keys.QUERY, torch.tensor([query]))
        return td
