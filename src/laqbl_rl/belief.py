"""Belief over possible LTLs (paper Section IV.A, Eq. 2) and the episode semantics built on it:
the hidden truth progression, the reward R_b with the bonus r~ (Eq. 3, Section V.B.1) and termination.

Pure Python (no torch): the TorchRL transform :class:`laqbl_rl.transforms.BeliefProgression` keeps
one :class:`EpisodeBelief` per environment and is the only user on the hot path.

**Branches.** A support element is a *branch* ``(psi, u)``: the possible LTL ``psi`` and, progressed by
the same events, the task's uncertain disjunction ``u`` (``FALSE`` when the task has none). ``u`` is
bookkeeping for the r~ bonus and the reactivity metric; the policy only ever sees ``psi`` and ``b``.

**Update (Eq. 2).** With detector output ``O`` over ``P' = P + {null}``::

    b'(psi') = sum_{p in P', psi} O(p) b(psi) 1[prog(sigma^p, psi) = psi']

``sigma^p = {p}``, and the null proposition progresses with the empty set. Identical results merge.
The support is capped at ``K`` (default :data:`DEFAULT_MAX_SUPPORT`): the heaviest ``K`` branches are
kept and renormalised, and the dropped mass is accounted in ``pruned_mass`` (the share of the
episode's initial belief dropped so far, in [0, 1]) and ``pruned_branches`` (how many branches), so
nothing disappears silently.

**Truth and reward** (see README, "Semantics"):

* ``psi_truth`` progresses in lock-step with the belief: by the labeling function's true propositions
  on steps where the detector was queried, by the empty set otherwise. So (up to the K cap) the belief's
  support always contains ``psi_truth``.
* The episode terminates when any branch with positive belief has become ``true`` or ``false``.
* Reward at that step: 1 if ``psi_truth`` is ``true``, else 0; plus ``r~`` (paper: 0.4) when the truth
  completed the uncertain disjunction (its ``u`` is ``true``). No other reward.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .ltl import FALSE, TRUE, Formula, parse, progress
from .ltl.samplers import Task

__all__ = ["DEFAULT_MAX_SUPPORT", "EMPTY", "Belief", "EpisodeBelief", "StepOutcome", "annealed_bonus"]

DEFAULT_MAX_SUPPORT = 8
EMPTY: frozenset = frozenset()

Evidence = Sequence[tuple[frozenset, float]]  # (sigma^p, O(p)) for the p with O(p) > 0


class Belief:
    """A distribution over branches ``(psi, u)`` (paper Eq. 2). Mutable; :meth:`update` works in place.

    Args:
        formula: the initial instruction phi (belief 1).
        uncertain: the task's uncertain disjunction (``FALSE`` if none).
        max_support: K, the support cap.
    """

    __slots__ = ("max_support", "pruned_branches", "pruned_mass", "weights")

    def __init__(self, formula: Formula, uncertain: Formula = FALSE, max_support: int = DEFAULT_MAX_SUPPORT):
        if max_support < 1:
            raise ValueError(f"max_support (K) must be >= 1, got {max_support}")
        self.weights: dict[tuple[Formula, Formula], float] = {(formula, uncertain): 1.0}
        self.max_support = max_support
        self.pruned_mass = 0.0
        self.pruned_branches = 0

    # -- queries -----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.weights)

    def formulas(self) -> dict[Formula, float]:
        """b(psi), summing branches that share psi."""
        out: dict[Formula, float] = {}
        for (f, _), w in self.weights.items():
            out[f] = out.get(f, 0.0) + w
        return out

    def branches(self) -> list[tuple[Formula, Formula, float]]:
        """(psi, u, b) sorted by decreasing belief (ties by text, so the order is reproducible)."""
        return sorted(((f, u, w) for (f, u), w in self.weights.items()), key=lambda t: (-t[2], str(t[0])))

    def most_likely(self) -> Formula:
        return self.branches()[0][0]

    @property
    def decided(self) -> bool:
        """Some branch with positive belief is ``true`` or ``false``: the agent believes the task is decided."""
        return any(f is TRUE or f is FALSE for (f, _) in self.weights)

    def completes_light_branch_only(self, sigma: frozenset, threshold: float) -> bool:
        """Would progressing by ``sigma`` make a branch of belief below ``threshold`` ``true`` while the
        heaviest branch does not become ``true``? (The reading that ends an episode with 0 after an Expert
        reading: the light branch's goal; ``env.light_query_veto``, beyond the paper.)"""
        if not sigma or len(self.weights) < 2:
            return False
        ranked = self.branches()
        if progress(ranked[0][0], sigma) is TRUE:
            return False
        return any(w < threshold and progress(f, sigma) is TRUE for f, _u, w in ranked[1:])

    # -- updates -----------------------------------------------------------------------------------
    def update(self, evidence: Evidence) -> bool:
        """Eq. 2 with ``evidence`` = [(sigma^p, O(p)), ...] (O(p) > 0). Returns whether the belief changed."""
        if len(evidence) == 1 and evidence[0][0] is EMPTY:  # null only: the common case, no reweighting
            return self._progress_all(EMPTY)
        new: dict[tuple[Formula, Formula], float] = {}
        for (f, u), w in self.weights.items():
            for sigma, o in evidence:
                key = (progress(f, sigma), progress(u, sigma))
                new[key] = new.get(key, 0.0) + w * o
        total = sum(new.values())
        if total <= 0.0:
            raise ValueError(f"evidence has no positive probability: {evidence!r}")
        changed = new.keys() != self.weights.keys() or any(
            abs(new[k] / total - self.weights[k]) > 1e-12 for k in new
        )
        self.weights = {k: w / total for k, w in new.items()}
        self._cap()
        return changed

    def update_most_likely(self, evidence: Evidence, rng: random.Random) -> bool:
        """The LTL2Action baseline's *most likely* progression (Shah et al.): the support stays one
        branch, progressed by the proposition with the highest O(p); ties are broken uniformly at random."""
        best = max(o for _, o in evidence)
        top = [sigma for sigma, o in evidence if o >= best - 1e-12]
        sigma = top[0] if len(top) == 1 else rng.choice(top)
        return self._progress_all(sigma)

    def _progress_all(self, sigma: frozenset) -> bool:
        new: dict[tuple[Formula, Formula], float] = {}
        changed = False
        for (f, u), w in self.weights.items():
            key = (progress(f, sigma), progress(u, sigma))
            changed = changed or key[0] is not f or key[1] is not u
            new[key] = new.get(key, 0.0) + w
        if changed:
            self.weights = new
        return changed

    def _cap(self) -> None:
        if len(self.weights) <= self.max_support:
            return
        ranked = self.branches()
        kept, dropped = ranked[: self.max_support], ranked[self.max_support :]
        mass = sum(w for _, _, w in dropped)
        # as a share of the episode's initial belief: what was kept so far loses the fraction `mass`
        self.pruned_mass = 1.0 - (1.0 - self.pruned_mass) * (1.0 - mass)
        self.pruned_branches += len(dropped)
        keep_total = 1.0 - mass
        self.weights = {(f, u): w / keep_total for f, u, w in kept}

    # -- persistence -------------------------------------------------------------------------------
    def to_state(self) -> dict:
        return {
            "branches": [(str(f), str(u), w) for f, u, w in self.branches()],
            "max_support": self.max_support,
            "pruned_mass": self.pruned_mass,
            "pruned_branches": self.pruned_branches,
        }

    @classmethod
    def from_state(cls, state: dict) -> Belief:
        b = cls(TRUE, FALSE, state["max_support"])
        b.weights = {(parse(f), parse(u)): float(w) for f, u, w in state["branches"]}
        b.pruned_mass = float(state["pruned_mass"])
        b.pruned_branches = int(state["pruned_branches"])
        return b


@dataclass(frozen=True)
class StepOutcome:
    """What one step did to an episode. ``reward`` is R_b plus the r~ bonus (0 unless ``terminated``)."""

    terminated: bool
    reward: float
    success: bool  #: psi_truth is true at termination
    truth_uncertain: bool  #: the truth completed the uncertain disjunction (r~ paid)
    completed_uncertain: bool  #: a belief branch that became true had completed the uncertain disjunction
    changed: bool  #: the belief changed (its graph tensors must be re-encoded)
    completed_weight: float = 0.0  #: belief of the branches that are ``true`` when the episode ends


def annealed_bonus(frames: int, bonus: float, start: float | None = None, anneal_frames: int = 0) -> float:
    """The r~ of an episode that starts after ``frames`` env frames of training, under the bonus schedule
    (beyond the paper, which keeps r~ fixed; README "The bonus schedule")::

        r~(f) = start + (bonus - start) * min(f / anneal_frames, 1)

    ``start=None`` (or ``anneal_frames=0``): ``bonus`` throughout (the paper). From ``anneal_frames`` on it is
    ``bonus``, so a run trained past the schedule optimises the paper's objective.
    """
    if start is None or anneal_frames <= 0:
        return float(bonus)
    t = min(max(frames, 0) / anneal_frames, 1.0)
    return float(start + (bonus - start) * t)


class EpisodeBelief:
    """One episode's belief, truth and reward (module docstring has the semantics).

    Args:
        task: the instruction and its uncertain disjunction.
        bonus: r~, paid with the reward when the truth completes the uncertain disjunction (paper: 0.4).
        max_support: K.
        most_likely: the LTL2Action baseline: keep only the most likely progression.
    """

    __slots__ = ("belief", "bonus", "most_likely", "task", "truth", "truth_u")

    def __init__(self, task: Task, bonus: float = 0.4, max_support: int = DEFAULT_MAX_SUPPORT,
                 most_likely: bool = False):
        self.task = task
        self.belief = Belief(task.formula, task.uncertain, 1 if most_likely else max_support)
        self.truth = task.formula
        self.truth_u = task.uncertain
        self.bonus = float(bonus)
        self.most_likely = most_likely

    def step(self, evidence: Evidence, truth_props: Iterable[str] | frozenset, rng: random.Random | None = None
             ) -> StepOutcome:
        """Advance one env step: the belief by ``evidence`` (Eq. 2), the truth by ``truth_props`` (the
        labeling function's propositions if the detector was queried, else the empty set)."""
        if self.most_likely:
            changed = self.belief.update_most_likely(evidence, rng or random)
        else:
            changed = self.belief.update(evidence)
        if isinstance(truth_props, (str, bytes)):
            raise TypeError(f"truth_props must be a set of proposition names such as {{'a'}}, not the string "
                            f"{truth_props!r} (a string would be read as the set of its letters)")
        sigma = truth_props if isinstance(truth_props, frozenset) else frozenset(truth_props)
        self.truth = progress(self.truth, sigma)
        self.truth_u = progress(self.truth_u, sigma)
        if not self.belief.decided:
            return StepOutcome(False, 0.0, False, False, False, changed)
        success = self.truth is TRUE
        truth_u = success and self.truth_u is TRUE
        completed_u = any(f is TRUE and u is TRUE for (f, u) in self.belief.weights)
        completed_w = sum(w for (f, _), w in self.belief.weights.items() if f is TRUE)
        reward = (1.0 if success else 0.0) + (self.bonus if truth_u else 0.0)
        return StepOutcome(True, reward, success, truth_u, completed_u, changed, completed_w)

    def to_state(self) -> dict:
        return {
            "formula": str(self.task.formula),
            "uncertain": str(self.task.uncertain),
            "belief": self.belief.to_state(),
            "truth": str(self.truth),
            "truth_u": str(self.truth_u),
            "bonus": self.bonus,
            "most_likely": self.most_likely,
        }

    @classmethod
    def from_state(cls, state: dict) -> EpisodeBelief:
        e = cls(Task(parse(state["formula"]), parse(state["uncertain"])), state["bonus"],
                most_likely=state["most_likely"])
        e.belief = Belief.from_state(state["belief"])
        e.truth = parse(state["truth"])
        e.truth_u = parse(state["truth_u"])
        return e
