"""A human operator as the event detector (the paper's interactive demonstration, Section VI.C, and its
Discussion: "a workflow with several options and the corresponding uncertainty for the robot").

``HumanDetector`` is an :class:`~laqbl_rl.transforms.EventDetector` that takes the stack's detector place
(``HumanDetector -> QueryTurns / QueryAsAction -> BeliefProgression``, the same stack as the synthetic
detector's) and asks an *operator* for O on the steps where the query reaches the detector **and** the true
event lies in an uncertain group (pipe: the gauge, ``normal`` / ``abnormal``). Elsewhere it is the synthetic
detector of ``kind`` (default ``"perfect"``): away from uncertain cells every kind reports the truth with
certainty (``O(null) = 1`` on an empty cell), and on steps that are not queried O does not reach the belief.

The operator is any callable ``operator(request: QueryRequest) -> Mapping[str, float] | None``:

=====================  ===================================================================================
what it gets           a :class:`QueryRequest`: ``env`` (row of the batch), ``step`` (the env's
                       ``step_count``, or -1), ``group`` (the names it chooses among, e.g. ``("normal",
                       "abnormal")``) and ``observation`` (that row of the env's ``observation``: pipe uint8
                       [3, 60, 80], the hand camera; ``None`` if the env has no such key).
what it returns        O over ``group`` and ``"null"``: non-negative, summing to 1 (names left out are 0),
                       e.g. ``{"normal": 0.75, "abnormal": 0.25}``; anything else raises ``ValueError``.
                       ``None``: no answer came (the operator timed out): that env's episode ends cleanly,
                       ``truncated`` (not a task outcome: reward 0, the belief unchanged, O = null), with
                       ``operator_timed_out`` set on that step.
=====================  ===================================================================================

The operator is called synchronously inside ``env.step``: a web page's operator blocks there until the
answer comes (:mod:`laqbl_rl.inspect`); a scripted operator (a plain function) stands in for tests.

Keys written, besides :class:`EventDetector`'s (``detector_output`` float [B, P+1] carries the answer in the
group's columns and the null column, 0 in the others):

=========================  ===========  ===============================================================
key                        shape/dtype  meaning
=========================  ===========  ===============================================================
``operator_asked``         [B] bool     the operator was asked at this step
``operator_timed_out``     [B] bool     it gave no answer: the episode ended here (``truncated``, ``done``)
=========================  ===========  ===============================================================

Which steps are queried follows the stack's query transform (found on the env this transform is on), from the
action it receives: ``phase == 1`` and ``query == 1`` (``QueryTurns``), ``phase == 1`` (``QueryTurns(query_policy=
False)``), the query action (``QueryAsAction``); every step with no query transform. Imports nothing from
``envs``, ``models`` or ``training``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import torch
from torchrl.data import Binary, Composite
from torchrl.envs.transforms import Compose

from .. import keys
from ..methods import QUERY_PHASE
from .event_detector import EventDetector
from .query import _QUERY_REQUESTED, QueryAsAction, _QueryBase

__all__ = ["NULL", "OPERATOR_ASKED", "OPERATOR_TIMED_OUT", "HumanDetector", "QueryRequest", "check_answer"]

OPERATOR_ASKED = "operator_asked"  #: bool [B]: the operator was asked at this step
OPERATOR_TIMED_OUT = "operator_timed_out"  #: bool [B]: no answer came: the episode ended (truncated) here
NULL = "null"  #: the null proposition's name in an operator's answer

Operator = Callable[["QueryRequest"], "Mapping[str, float] | None"]


@dataclass(frozen=True)
class QueryRequest:
    """What the operator is asked: which env, at which step, choosing among ``group`` (plus ``"null"``)."""

    env: int
    step: int
    group: tuple[str, ...]
    observation: torch.Tensor | None  #: that env's ``observation`` row (pipe: uint8 [3, 60, 80])


def check_answer(answer, group: Sequence[str]) -> dict[str, float]:
    """``answer`` as O over ``group`` + ``"null"`` (every name, 0 where left out), or ``ValueError`` saying why."""
    names = (*group, NULL)
    if not isinstance(answer, Mapping):
        raise ValueError(f"HumanDetector: the operator must return a mapping over {names} (or None: no answer), "
                         f"got {type(answer).__name__}")
    unknown = sorted(str(k) for k in answer if k not in names)
    if unknown:
        raise ValueError(f"HumanDetector: the operator's answer names {unknown}, which are not among {names}")
    out = {}
    for name in names:
        v = answer.get(name, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"HumanDetector: O({name}) must be a finite number >= 0, got {v!r}")
        out[name] = float(v)
    total = sum(out.values())
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"HumanDetector: the operator's O must sum to 1 over {names}, got {total} ({answer!r})")
    return out


class HumanDetector(EventDetector):
    """EventDetector whose output on queried uncertain cells is an operator's answer (module docstring).

    Args:
        propositions, uncertain_groups: as :class:`EventDetector`.
        operator: the callable asked for O; ``None`` until one is attached (``detector.operator = f``):
            a query that reaches it before raises ``RuntimeError``.
        kind, p_expert, p_high, p_low, seed: the synthetic detector used on the other steps (default
            ``"perfect"``; any kind is the truth away from uncertain cells).
    """

    def __init__(self, propositions: Sequence[str], uncertain_groups: Sequence[Sequence[str]] = (("a", "b"),),
                 operator: Operator | None = None, kind: str = "perfect", p_expert: float = 0.5,
                 p_high: float = 0.95, p_low: float = 0.5, seed: int | None = None):
        super().__init__(propositions, uncertain_groups, kind=kind, p_expert=p_expert, p_high=p_high, p_low=p_low,
                         seed=seed)
        self.out_keys = [*self.out_keys, OPERATOR_ASKED, OPERATOR_TIMED_OUT]
        self.operator = operator
        self._null = len(self.propositions)

    # -- which steps the operator answers -------------------------------------------------------------
    def _query_transform(self):
        """The stack's query transform after this one (``None``: there is none), from the env it is on."""
        transforms = getattr(getattr(self, "container", None), "transform", None)
        found = [t for t in (transforms if isinstance(transforms, Compose) else ()) if isinstance(t, _QueryBase)]
        return found[0] if found else None

    def _queried(self, td, b: int) -> torch.Tensor:
        """bool [B]: the detector's output reaches the belief at this step (as the query transform decides)."""
        q = self._query_transform()
        if q is None:  # no query transform: O reaches the belief at every step
            return torch.ones(b, dtype=torch.bool)
        if isinstance(q, QueryAsAction):  # its decision, set on the data by its inverse
            return td.get(_QUERY_REQUESTED).reshape(b).bool()
        on_query = td.get(keys.PHASE).reshape(b) == QUERY_PHASE
        return on_query & (td.get(keys.QUERY).reshape(b) == 1) if q.query_policy else on_query

    # -- TorchRL hooks --------------------------------------------------------------------------------
    def _reset(self, tensordict, tensordict_reset):
        tensordict_reset = super()._reset(tensordict, tensordict_reset)
        b = tensordict_reset.get(keys.LABELS).shape[0]
        tensordict_reset.set(OPERATOR_ASKED, torch.zeros(b, dtype=torch.bool))
        tensordict_reset.set(OPERATOR_TIMED_OUT, torch.zeros(b, dtype=torch.bool))
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        next_tensordict = self._write(next_tensordict)
        labels = next_tensordict.get(keys.LABELS)
        b = labels.shape[0]
        group_of = self.group_of.to(labels.device)
        on_group = labels & (group_of >= 0)  # [B, P]: the true event, where it lies in an uncertain group
        ask = self._queried(tensordict, b).to(labels.device) & on_group.any(-1)
        timed_out = torch.zeros(b, dtype=torch.bool, device=labels.device)
        if ask.any():
            out = next_tensordict.get(keys.DETECTOR_OUTPUT).clone()
            obs = next_tensordict.get(keys.OBSERVATION, None)
            steps = next_tensordict.get(keys.STEP_COUNT, None)
            for i in ask.nonzero().squeeze(-1).tolist():
                gi = int(group_of[on_group[i]].max())
                members = self.groups[gi].tolist()
                group = tuple(self.propositions[j] for j in members)
                request = QueryRequest(env=i, step=-1 if steps is None else int(steps[i].reshape(-1)[0]),
                                       group=group, observation=None if obs is None else obs[i])
                if self.operator is None:
                    raise RuntimeError("HumanDetector has no operator: pass operator=<callable> or attach one "
                                       "(detector.operator = f, as laqbl_rl.inspect's session does)")
                answer = self.operator(request)
                row = torch.zeros(out.shape[-1], dtype=out.dtype)
                if answer is None:
                    timed_out[i] = True
                    row[self._null] = 1.0
                else:
                    o = check_answer(answer, group)
                    for j, name in zip(members, group):
                        row[j] = o[name]
                    row[self._null] = o[NULL]
                out[i] = row.to(out.device)
            next_tensordict.set(keys.DETECTOR_OUTPUT, out)
        next_tensordict.set(OPERATOR_ASKED, ask)
        next_tensordict.set(OPERATOR_TIMED_OUT, timed_out)
        if timed_out.any():
            cut = timed_out.unsqueeze(-1)
            truncated = next_tensordict.get(keys.TRUNCATED, None)
            next_tensordict.set(keys.TRUNCATED, cut if truncated is None else truncated | cut)
            next_tensordict.set(keys.DONE, next_tensordict.get(keys.DONE) | cut)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec = super().transform_observation_spec(observation_spec)
        shape = observation_spec.shape
        observation_spec[OPERATOR_ASKED] = Binary(n=None, shape=shape, dtype=torch.bool)
        observation_spec[OPERATOR_TIMED_OUT] = Binary(n=None, shape=shape, dtype=torch.bool)
        return observation_spec
