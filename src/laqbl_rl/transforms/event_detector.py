"""The uncertain event detector as a TorchRL transform (paper Section IV.A, Definition 1; Sections
V.A and V.B.1 for the detectors used in the experiments).

``EventDetector`` reads the labeling function's true propositions (key ``labels``, bool [B,P]) and
writes the detector output ``O(p|s)`` over ``P' = P + {null}`` (key ``detector_output``, float
[B,P+1], the null proposition in the last column). It computes O at every step; whether O reaches the
belief is decided downstream by a query transform.

Detector model. Every detector is *calibrated with confidence p*: on a cell whose true event ``t``
lies in an uncertain group (grid: ``{a, b}``; pipe: ``{normal, abnormal}``), with probability ``p``
it reports ``O(t) = p`` and spreads ``1 - p`` over the other members; otherwise it reports ``p`` on a
uniformly drawn wrong member and spreads ``1 - p`` over the rest (with two members: "the reverse").
Each query is an independent draw. Away from uncertain cells it reports the truth with certainty, and
``O(null) = 1`` on a cell with no event. ``p`` is drawn once per episode by ``kind``:

========================  ==========================================================================
``kind``                  per-episode confidence p
========================  ==========================================================================
``"expert_beginner"``     Expert (p = ``p_high``, paper 0.95) with probability ``p_expert``, else
                          Beginner (p = ``p_low``, paper 0.5: always 0.5/0.5). Section V.B.1.
``"accuracy"``            uniform over {0.60, 0.61, ..., 1.00}. Section V.A.
``"perfect"``             p = 1: the labeling function itself.
========================  ==========================================================================

The drawn kind is written to ``detector_kind`` (0 Expert, 1 Beginner, 2 accuracy, 3 perfect) for
evaluation, and ``uncertain_cell`` (bool [B]) says whether the true event of the current state lies in an
uncertain group (the agent is on an ab cell); no policy in this project reads either.

At most one proposition may be true per step (``sigma^p = {p}`` in the paper); more raises an error.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torchrl.data import Binary, Bounded, Categorical, Composite
from torchrl.envs.transforms import Transform

from .. import keys
from ._util import check_labels, check_not_yet, check_when_stacked, reset_mask

__all__ = ["ACCURACY", "BEGINNER", "DETECTOR_KINDS", "EXPERT", "PERFECT", "EventDetector"]

EXPERT, BEGINNER, ACCURACY, PERFECT = 0, 1, 2, 3
DETECTOR_KINDS = ("expert_beginner", "accuracy", "perfect")


def _check_prob(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
    return value


class EventDetector(Transform):
    """Labels -> detector output O over P' (module docstring has the model).

    Args:
        propositions: the environment's proposition names, in the order of its ``labels`` columns.
        uncertain_groups: groups of propositions the detector confuses with each other.
        kind: ``"expert_beginner"`` | ``"accuracy"`` | ``"perfect"``.
        p_expert: probability that an episode draws the Expert (paper: 0.95 or 0.5).
        p_high, p_low: the Expert's and the Beginner's confidence (paper: 0.95 and 0.5).
        seed: seed of this transform's own generator (TorchRL does not seed transforms).
    """

    def __init__(self, propositions: Sequence[str], uncertain_groups: Sequence[Sequence[str]] = (("a", "b"),),
                 kind: str = "expert_beginner", p_expert: float = 0.5, p_high: float = 0.95,
                 p_low: float = 0.5, seed: int | None = None):
        super().__init__(in_keys=[keys.LABELS],
                         out_keys=[keys.DETECTOR_OUTPUT, keys.DETECTOR_KIND, keys.UNCERTAIN_CELL])
        self.propositions = tuple(propositions)
        if kind not in DETECTOR_KINDS:
            raise ValueError(f"unknown detector kind {kind!r}; choose one of {DETECTOR_KINDS}")
        self.kind = kind
        self.p_expert = _check_prob("p_expert", p_expert)
        self.p_high = _check_prob("p_high", p_high)
        self.p_low = _check_prob("p_low", p_low)
        index = {p: i for i, p in enumerate(self.propositions)}
        groups = []
        for g in uncertain_groups:
            missing = [p for p in g if p not in index]
            if missing or len(g) < 2:
                raise ValueError(f"uncertain group {tuple(g)} must name >= 2 of the propositions {self.propositions}")
            groups.append(torch.tensor([index[p] for p in g]))
        self.groups = groups
        # group_of[j] = which group proposition j belongs to (-1: none)
        group_of = torch.full((len(self.propositions),), -1, dtype=torch.long)
        for gi, g in enumerate(groups):
            group_of[g] = gi
        self.register_buffer("group_of", group_of)
        self._group_of_col = torch.cat([group_of, torch.tensor([-1])])  # plus the null column
        self.generator = torch.Generator().manual_seed(0 if seed is None else int(seed))
        self.confidence: torch.Tensor | None = None  # [B] per-episode p
        self.detector_kind: torch.Tensor | None = None  # [B]

    # -- per-episode draw --------------------------------------------------------------------------
    def _draw(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        g = self.generator
        if self.kind == "expert_beginner":
            expert = torch.rand(n, generator=g) < self.p_expert
            conf = torch.where(expert, self.p_high, self.p_low)
            kind = torch.where(expert, EXPERT, BEGINNER)
        elif self.kind == "accuracy":
            conf = (60 + torch.randint(0, 41, (n,), generator=g)).float() / 100.0
            kind = torch.full((n,), ACCURACY)
        else:
            conf = torch.ones(n)
            kind = torch.full((n,), PERFECT)
        return conf.float(), kind.long()

    def _reset(self, tensordict, tensordict_reset):
        labels = tensordict_reset.get(keys.LABELS)
        b = labels.shape[0]
        mask = reset_mask(tensordict, b, self)
        if self.confidence is None or self.confidence.shape[0] != b:
            self.confidence, self.detector_kind = self._draw(b)
        elif mask.any():
            conf, kind = self._draw(int(mask.sum()))
            self.confidence[mask] = conf
            self.detector_kind[mask] = kind
        return self._write(tensordict_reset)

    def _step(self, tensordict, next_tensordict):
        return self._write(next_tensordict)

    def _write(self, td):
        labels = td.get(keys.LABELS)
        td.set(keys.DETECTOR_OUTPUT, self.detect(labels, self.confidence))
        td.set(keys.DETECTOR_KIND, self.detector_kind.clone())
        td.set(keys.UNCERTAIN_CELL, (labels & (self.group_of >= 0)).any(-1))
        return td

    # -- the detector itself -----------------------------------------------------------------------
    def detect(self, labels: torch.Tensor, confidence: torch.Tensor) -> torch.Tensor:
        """O [B, P+1] for true-label rows ``labels`` [B, P] and per-env confidences [B]."""
        if labels.ndim != 2 or labels.shape[-1] != len(self.propositions):
            raise ValueError(
                f"EventDetector: labels must be [B, {len(self.propositions)}] (a batched env, one column per "
                f"proposition), got {tuple(labels.shape)}; wrap an unbatched env in torchrl.envs.SerialEnv(1, ...)"
            )
        b, n_props = labels.shape
        counts = labels.sum(-1)
        if int(counts.max()) > 1:
            raise ValueError(
                "EventDetector: more than one proposition is true in a state; the detector model "
                "(paper Def. 1, sigma^p = {p}) needs at most one per step"
            )
        # the column of the true event, the null column P where nothing holds
        true_idx = torch.where(counts > 0, labels.to(torch.uint8).argmax(-1), n_props)
        out = torch.nn.functional.one_hot(true_idx, n_props + 1).float()
        if not self.groups:
            return out
        group = self._group_of_col[true_idx]
        for gi, members in enumerate(self.groups):
            rows = (group == gi).nonzero().squeeze(-1)
            if rows.numel() == 0:
                continue
            m = members.numel()
            p = confidence[rows]
            t = true_idx[rows]
            correct = torch.rand(rows.numel(), generator=self.generator) < p
            # the member that receives p: the truth if correct, else a uniformly drawn wrong member
            pos_true = (members.unsqueeze(0) == t.unsqueeze(1)).float().argmax(-1)
            shift = 1 + torch.randint(0, m - 1, (rows.numel(),), generator=self.generator)
            pos_top = torch.where(correct, pos_true, (pos_true + shift) % m)
            vals = ((1.0 - p) / (m - 1)).unsqueeze(1).expand(-1, m).clone()
            vals.scatter_(1, pos_top.unsqueeze(1), p.unsqueeze(1))
            block = out[rows]
            block[:, members] = vals
            out[rows] = block
        return out

    # -- specs and state ---------------------------------------------------------------------------
    def set_container(self, container) -> None:
        super().set_container(container)
        check_when_stacked(self)  # a wrong stack fails when it is built (_util.check_when_stacked)

    def _check_observation_spec(self, observation_spec: Composite) -> None:
        """What this transform reads must be there: ``labels`` (bool, one column per proposition), and
        nothing that a later transform of the stack writes."""
        check_labels(observation_spec, "EventDetector", len(self.propositions))
        check_not_yet(observation_spec, keys.EVIDENCE, "EventDetector", "QueryTurns/QueryAsAction")
        check_not_yet(observation_spec, keys.BELIEF_WEIGHTS, "EventDetector", "BeliefProgression")

    def _check_action_spec(self, action_spec: Composite) -> None:
        pass

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._check_observation_spec(observation_spec)
        shape = observation_spec.shape
        n = len(self.propositions) + 1
        observation_spec[keys.DETECTOR_OUTPUT] = Bounded(0.0, 1.0, shape=(*shape, n), dtype=torch.float32)
        observation_spec[keys.DETECTOR_KIND] = Categorical(4, shape=shape, dtype=torch.int64)
        observation_spec[keys.UNCERTAIN_CELL] = Binary(n=None, shape=shape, dtype=torch.bool)
        return observation_spec

    def get_extra_state(self):
        return {"generator": self.generator.get_state(), "confidence": self.confidence,
                "detector_kind": self.detector_kind}

    def set_extra_state(self, state):
        self.generator.set_state(state["generator"])
        self.confidence = None if state["confidence"] is None else state["confidence"].clone()
        self.detector_kind = None if state["detector_kind"] is None else state["detector_kind"].clone()
