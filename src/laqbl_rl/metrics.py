"""The paper's evaluation metrics (Section V.B.3, Table I), accumulated from stepped tensordicts.

Per finished episode we record its return, length, and the flags the transforms write at its last step.
Aggregates (keys of :meth:`EpisodeMetrics.summary`, README "Metrics" defines them):

=========================  ===========================================================================
``return_mean``/``_std``   undiscounted episode return (RT)
``success_rate``           fraction of episodes that ended with psi_truth = true
``reactivity``             fraction that ended by completing, *in the belief*, a branch of the uncertain
                           disjunct (the agent's behaviour, whether or not the truth agreed); the paper's
                           Fig. 3(c) quantity
``reactivity_accuracy``    the paper's RCT: an episode is correct when it went through the uncertain
                           disjunct with an Expert detector, or ended by completing the other disjunct
                           with a Beginner; timeouts and query failures are incorrect. Over Expert and
                           Beginner episodes only (NaN if there are none)
``empty_cell_visits_mean`` NEs: move steps that ended on a cell with no event, per episode
``queries_mean``           queries per episode
``empty_query_rate``       queries on empty cells / all queries
``query_failure_rate``     fraction of episodes ended by a query failure
``episode_length_mean``    env steps per episode (move and query steps)
=========================  ===========================================================================
"""

from __future__ import annotations

import math

import torch

from . import keys
from .transforms.event_detector import BEGINNER, EXPERT

__all__ = ["EpisodeMetrics"]

_FIELDS = ("return", "length", "success", "reactive", "kind", "failed", "terminated", "queries",
           "empty_queries", "empty_visits")


class EpisodeMetrics:
    """Accumulates finished episodes from ``next`` tensordicts of shape [B] (one env step).

    Call :meth:`update` after every step with the step's ``next`` tensordict; ``quota`` (episodes per
    env) makes the sample unbiased when B envs run in parallel (short episodes would otherwise be
    over-represented among the first N to finish).
    """

    def __init__(self, num_envs: int, quota: int | None = None):
        self.num_envs = num_envs
        self.quota = quota
        self._ret = torch.zeros(num_envs, dtype=torch.float64)
        self._count = torch.zeros(num_envs, dtype=torch.long)
        self.episodes: dict[str, list] = {k: [] for k in _FIELDS}

    def __len__(self) -> int:
        return len(self.episodes["return"])

    @property
    def complete(self) -> bool:
        return self.quota is not None and bool((self._count >= self.quota).all())

    def update(self, nxt) -> None:
        self._ret += nxt.get(keys.REWARD).reshape(self.num_envs).double()
        done = nxt.get(keys.DONE).reshape(self.num_envs)
        if not done.any():
            return
        take = done if self.quota is None else done & (self._count < self.quota)
        idx = take.nonzero().squeeze(-1)
        if idx.numel():
            g = lambda k: nxt.get(k).reshape(self.num_envs)[idx]
            e = self.episodes
            e["return"] += self._ret[idx].tolist()
            e["length"] += g(keys.STEP_COUNT).tolist()
            e["success"] += g(keys.SUCCESS).tolist()
            e["reactive"] += g(keys.COMPLETED_UNCERTAIN).tolist()
            e["kind"] += g(keys.DETECTOR_KIND).tolist()
            e["failed"] += g(keys.QUERY_FAILED).tolist()
            e["terminated"] += g(keys.TERMINATED).tolist()
            e["queries"] += g(keys.QUERY_COUNT).tolist()
            e["empty_queries"] += g(keys.EMPTY_QUERY_COUNT).tolist()
            e["empty_visits"] += g(keys.EMPTY_VISIT_COUNT).tolist()
        self._count += done.long()
        self._ret[done] = 0.0

    def update_batch(self, batch) -> None:
        """Feed a collector batch of shape [B, T] (time last)."""
        for t in range(batch.shape[-1]):
            self.update(batch[..., t].get("next"))

    def summary(self) -> dict[str, float]:
        e = self.episodes
        n = len(e["return"])
        if n == 0:
            return {"episodes": 0}
        ret = torch.tensor(e["return"], dtype=torch.float64)
        mean = lambda xs: float(sum(xs)) / len(xs) if xs else math.nan
        correct = []
        for reactive, kind, failed, term in zip(e["reactive"], e["kind"], e["failed"], e["terminated"]):
            completed = term and not failed  # the belief decided (not a timeout, not a failure)
            if kind == EXPERT:
                correct.append(completed and reactive)
            elif kind == BEGINNER:
                correct.append(completed and not reactive)
        queries = sum(e["queries"])
        return {
            "episodes": n,
            "return_mean": float(ret.mean()),
            "return_std": float(ret.std(unbiased=False)),
            "success_rate": mean(e["success"]),
            "reactivity": mean(e["reactive"]),
            "reactivity_accuracy": mean(correct),
            "empty_cell_visits_mean": mean(e["empty_visits"]),
            "queries_mean": mean(e["queries"]),
            "empty_query_rate": (sum(e["empty_queries"]) / queries) if queries else 0.0,
            "query_failure_rate": mean(e["failed"]),
            "episode_length_mean": mean(e["length"]),
        }
