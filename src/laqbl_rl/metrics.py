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
``qfr``                    the paper's QFR (Table I): query failures / queries made on cells with no
                           event, both summed over all episodes; ``None`` when no query was made on an
                           empty cell (a method or policy that never queries there); the totals are
                           ``empty_queries`` and ``empty_query_failures``
``episode_length_mean``    env steps per episode (move and query steps)
``discounted_return_mean`` with ``gamma``: the return discounted from the episode start, on the clock of
                           ``discount`` (``per_decision``: gamma per decision of the action policy,
                           rewards between two of them undiscounted, as the trainer; ``per_step``:
                           gamma per env step): the objective the trainer optimises (README, "The
                           objective check")
=========================  ===========================================================================

**Diagnostics** (README, "Diagnostics"), for ``<kind>`` in ``expert`` / ``beginner`` (episodes of that
detector only):

=================================  ==================================================================
``<kind>/return_mean``             RT of those episodes
``<kind>/queried_ab``              share of episodes with a query on an ab cell that reached the belief
``<kind>/through_after_ab``        of those, the share that ended by completing (in the belief) the
                                   uncertain disjunct: the agent continued through
``<kind>/switched_after_ab``       of those, the share that ended by completing another disjunct
``<kind>/wrong_after_through``     of the ``through_after_ab`` episodes, the share that ended on a branch the
                                   truth did not take (reward 0): about 1 - p_high (0.05) with an Expert
                                   when the agent follows the branch the reading favoured, about 0.5 when
                                   it picks one of the two at random
``<kind>/wrong_branch``            share of episodes that ended on a believed branch the truth did not take
=================================  ==================================================================

and how episodes end (shares of all episodes): ``end/truth_completed`` (psi_truth became true: reward),
``end/wrong_branch`` (a believed branch that the truth did not take completed: reward 0; its mean belief
weight at that moment in ``end/wrong_branch_weight_mean``), ``end/query_failure``, ``end/timeout``.
"""

from __future__ import annotations

import math

import torch

from . import keys
from .methods import MOVE_PHASE
from .transforms.event_detector import BEGINNER, EXPERT

__all__ = ["EpisodeMetrics"]

_FIELDS = ("return", "discounted_return", "length", "success", "reactive", "kind", "failed", "terminated",
           "queries", "empty_queries", "empty_query_failures", "empty_visits", "ab_queries", "completed_weight")


class EpisodeMetrics:
    """Accumulates finished episodes from ``next`` tensordicts of shape [B] (one env step).

    Call :meth:`update` after every step with the step's ``next`` tensordict; ``quota`` (episodes per
    env) makes the sample unbiased when B envs run in parallel (short episodes would otherwise be
    over-represented among the first N to finish).
    """

    def __init__(self, num_envs: int, quota: int | None = None, gamma: float | None = None,
                 discount: str = "per_decision"):
        if discount not in ("per_decision", "per_step"):
            raise ValueError(f"discount={discount!r}: choose per_decision or per_step")
        if gamma is not None and not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.num_envs = num_envs
        self.quota = quota
        self.gamma = gamma
        self.discount = discount
        self._ret = torch.zeros(num_envs, dtype=torch.float64)
        self._dret = torch.zeros(num_envs, dtype=torch.float64)
        self._clock = torch.zeros(num_envs, dtype=torch.float64)  # discount exponent of the current step
        self._count = torch.zeros(num_envs, dtype=torch.long)
        self.episodes: dict[str, list] = {k: [] for k in _FIELDS}

    def __len__(self) -> int:
        return len(self.episodes["return"])

    @property
    def complete(self) -> bool:
        return self.quota is not None and bool((self._count >= self.quota).all())

    def update(self, nxt, decision: torch.Tensor | None = None) -> None:
        """``nxt``: the step's ``next`` tensordict; ``decision``: bool [B], whether the step was a decision
        of the action policy (its ``phase`` is 0; ``None``: every step is), for the per-decision clock."""
        r = nxt.get(keys.REWARD).reshape(self.num_envs).double()
        self._ret += r
        if self.gamma is not None:
            if self.discount == "per_step":
                self._dret += self.gamma**self._clock * r
                self._clock += 1.0
            else:  # the exponent counts the action policy's decisions before the current one
                d = torch.ones(self.num_envs) if decision is None else decision.reshape(self.num_envs).double()
                self._dret += self.gamma ** (self._clock + d - 1.0).clamp(min=0.0) * r
                self._clock += d
        done = nxt.get(keys.DONE).reshape(self.num_envs)
        if not done.any():
            return
        take = done if self.quota is None else done & (self._count < self.quota)
        idx = take.nonzero().squeeze(-1)
        if idx.numel():
            g = lambda k: nxt.get(k).reshape(self.num_envs)[idx]
            e = self.episodes
            e["return"] += self._ret[idx].tolist()
            e["discounted_return"] += self._dret[idx].tolist()
            e["length"] += g(keys.STEP_COUNT).tolist()
            e["success"] += g(keys.SUCCESS).tolist()
            e["reactive"] += g(keys.COMPLETED_UNCERTAIN).tolist()
            e["kind"] += g(keys.DETECTOR_KIND).tolist()
            e["failed"] += g(keys.QUERY_FAILED).tolist()
            e["terminated"] += g(keys.TERMINATED).tolist()
            e["queries"] += g(keys.QUERY_COUNT).tolist()
            e["empty_queries"] += g(keys.EMPTY_QUERY_COUNT).tolist()
            # a query fails only on an empty cell (transforms.query), and ends the episode: 0 or 1 per episode
            e["empty_query_failures"] += g(keys.QUERY_FAILED).long().tolist()
            e["empty_visits"] += g(keys.EMPTY_VISIT_COUNT).tolist()
            ab = nxt.get(keys.UNCERTAIN_QUERY_COUNT, None)
            e["ab_queries"] += [0] * idx.numel() if ab is None else ab.reshape(self.num_envs)[idx].tolist()
            cw = nxt.get(keys.COMPLETED_WEIGHT, None)
            e["completed_weight"] += [0.0] * idx.numel() if cw is None else cw.reshape(self.num_envs)[idx].tolist()
        self._count += done.long()
        self._ret[done] = 0.0
        self._dret[done] = 0.0
        self._clock[done] = 0.0

    def update_batch(self, batch) -> None:
        """Feed a collector batch of shape [B, T] (time last)."""
        phase = batch.get(keys.PHASE, None)
        for t in range(batch.shape[-1]):
            self.update(batch[..., t].get("next"), None if phase is None else phase[..., t] == MOVE_PHASE)

    def summary(self) -> dict[str, float | None]:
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
        out = {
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
            "empty_queries": sum(e["empty_queries"]),
            "empty_query_failures": sum(e["empty_query_failures"]),
            "qfr": (sum(e["empty_query_failures"]) / sum(e["empty_queries"])) if sum(e["empty_queries"]) else None,
            "episode_length_mean": mean(e["length"]),
        }
        if self.gamma is not None:
            out["discounted_return_mean"] = mean(e["discounted_return"])
        out.update(self._diagnostics())
        return out

    def _through(self, ab: list[int]) -> list[int]:
        """Of the episodes ``ab`` (indices, each with an ab-cell query), those that went through: ended by
        completing, in the belief, the uncertain disjunct (the ``through_after_ab`` episodes)."""
        e = self.episodes
        return [i for i in ab if e["terminated"][i] and not e["failed"][i] and e["reactive"][i]]

    def through_counts(self, kind: int = EXPERT) -> tuple[int, int]:
        """``(through, wrong)``: the episodes of detector ``kind`` that queried an ab cell and went through,
        and how many of them ended on a branch the truth did not take; ``wrong / through`` is
        ``<kind>/wrong_after_through``. The counts, so that several batches can be pooled (the trainer's
        bonus gate, :class:`~laqbl_rl.training.bonus_gate.BonusGate`)."""
        e = self.episodes
        ab = [i for i in range(len(e["return"])) if e["kind"][i] == kind and e["ab_queries"][i] > 0]
        through = self._through(ab)
        return len(through), sum(not e["success"][i] for i in through)

    def _diagnostics(self) -> dict[str, float]:
        e = self.episodes
        n = len(e["return"])
        out: dict[str, float] = {}
        for name, code in (("expert", EXPERT), ("beginner", BEGINNER)):
            rows = [i for i in range(n) if e["kind"][i] == code]
            if not rows:
                continue
            ab = [i for i in rows if e["ab_queries"][i] > 0]
            done_ok = lambda i: e["terminated"][i] and not e["failed"][i]
            out[f"{name}/episodes"] = len(rows)
            out[f"{name}/return_mean"] = sum(e["return"][i] for i in rows) / len(rows)
            out[f"{name}/queried_ab"] = len(ab) / len(rows)
            through = self._through(ab)
            out[f"{name}/through_after_ab"] = len(through) / len(ab) if ab else math.nan
            out[f"{name}/switched_after_ab"] = (sum(done_ok(i) and not e["reactive"][i] for i in ab) / len(ab)
                                                if ab else math.nan)
            out[f"{name}/wrong_after_through"] = (sum(not e["success"][i] for i in through) / len(through)
                                                  if through else math.nan)
            out[f"{name}/wrong_branch"] = sum(done_ok(i) and not e["success"][i] for i in rows) / len(rows)
        wrong = [i for i in range(n) if e["terminated"][i] and not e["failed"][i] and not e["success"][i]]
        out["end/truth_completed"] = sum(e["success"]) / n
        out["end/wrong_branch"] = len(wrong) / n
        out["end/wrong_branch_weight_mean"] = (sum(e["completed_weight"][i] for i in wrong) / len(wrong)
                                               if wrong else math.nan)
        out["end/query_failure"] = sum(e["failed"]) / n
        out["end/timeout"] = sum(not t for t in e["terminated"]) / n
        return out
