"""Query transforms: who decides when the event detector is queried (paper Section IV.B, BTMDP's
product action A_b = A_a x A_q; Section V.B.3 for the baselines and the query failure).

=====================  ==================================================================================
transform              behaviour
=====================  ==================================================================================
``QueryTurns``         LAQBL: steps alternate between a *move step* (phase ``MOVE_PHASE`` = 0: the
                       action policy's move reaches the base env) and a *query step* (``QUERY_PHASE``
                       = 1: the agent stays, and the query policy's ``query`` in {0, 1} decides
                       whether O reaches the belief). Each consumes one env step. Adds the ``query``
                       action and the ``phase`` observation. (Constants: :mod:`laqbl_rl.methods`.)
``QueryTurns(query_policy=False)``
                       the *belief + regular query* baseline: the same turns, every query step queries;
                       no ``query`` action.
``QueryAsAction``      the *query action* baseline: one action space with the moves plus one "query"
                       action (the last index); a query consumes a step and the agent stays.
=====================  ==================================================================================

All of them write ``evidence`` (float [B,P+1]): the detector output O when the detector was queried,
the null proposition (O({}) = 1) otherwise; and ``queried`` (bool [B]), which the truth progression
uses. **Query failure** (Section V.B.3): with probability ``query_failure_prob`` (paper 0.1; 0
disables it) a query on a cell with no event ends the episode (``terminated``), and nothing reaches the
belief, so the reward is 0. They count ``query_count``, ``empty_query_count`` (queries on cells with no
event), ``empty_visit_count`` (move steps that end on a cell with no event: the paper's NEs),
``uncertain_query_count`` (queries on an uncertain cell, as the detector's ``uncertain_cell`` tells, that
reached the belief; 0 without that key) and flag ``query_failed``.

**Staying put.** On query steps the base env must not move the agent: these transforms replace the move
with ``noop_action`` on its way to the base env (the grid env's action 4, *stay*), while the tensordict
keeps what the policy wrote. The moves exposed to the policy are ``0..n_moves-1``. For an env with no
no-op action, pass ``noop_action=None`` and ``n_moves=None``: the base env then receives the action
policy's output on query steps too (the env keeps moving), which is the best a wrapper can do.

These transforms are stateless: everything they need is in the tensordict, so they are correct under
partial resets and need nothing in ``state_dict`` but their generator.
"""

from __future__ import annotations

import torch
from torchrl.data import Binary, Categorical, Composite, MultiCategorical, Unbounded
from torchrl.envs.transforms import Transform

from .. import keys
from ..methods import MOVE_PHASE, N_QUERY_DECISIONS, QUERY_PHASE
from ._util import STACK_ORDER, check_labels, check_not_yet, check_when_stacked

__all__ = ["QueryAsAction", "QueryTurns"]

_QUERY_REQUESTED = "_query_requested"  # private: set by QueryAsAction's inverse for its _step
_COUNTERS = (keys.QUERY_COUNT, keys.EMPTY_QUERY_COUNT, keys.EMPTY_VISIT_COUNT, keys.UNCERTAIN_QUERY_COUNT)


class _QueryBase(Transform):
    """Shared mechanics: evidence, failure, counters, specs."""

    def __init__(self, *, n_moves: int | None, noop_action: int | None, query_failure_prob: float,
                 seed: int | None):
        super().__init__(in_keys=[keys.DETECTOR_OUTPUT, keys.LABELS],
                         out_keys=[keys.EVIDENCE, keys.QUERIED, keys.QUERY_FAILED, *_COUNTERS, keys.TERMINATED,
                                   keys.DONE])
        q = float(query_failure_prob)
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"query_failure_prob must be in [0, 1], got {query_failure_prob}")
        if (n_moves is None) != (noop_action is None):
            raise ValueError("pass both n_moves and noop_action (an env with a no-op), or neither")
        if n_moves is not None and n_moves < 1:
            raise ValueError(f"n_moves must be >= 1, got {n_moves}")
        if noop_action is not None and noop_action < 0:
            raise ValueError(f"noop_action must be one of the base env's actions (>= 0), got {noop_action}")
        self.n_moves = n_moves
        self.noop_action = noop_action
        self.query_failure_prob = q
        self.generator = torch.Generator().manual_seed(0 if seed is None else int(seed))

    # -- shared step logic -------------------------------------------------------------------------
    def _finish_step(self, td, next_td, queried: torch.Tensor, moved: torch.Tensor):
        labels = next_td.get(keys.LABELS)
        out = next_td.get(keys.DETECTOR_OUTPUT)
        empty = ~labels.any(-1)
        b = labels.shape[0]
        if self.query_failure_prob > 0:
            fail = queried & empty & (torch.rand(b, generator=self.generator) < self.query_failure_prob)
        else:
            fail = torch.zeros(b, dtype=torch.bool)
        ok = queried & ~fail
        null = torch.zeros_like(out)
        null[:, -1] = 1.0
        next_td.set(keys.EVIDENCE, torch.where(ok.unsqueeze(-1), out, null))
        next_td.set(keys.QUERIED, ok)
        next_td.set(keys.QUERY_FAILED, fail)
        next_td.set(keys.QUERY_COUNT, td.get(keys.QUERY_COUNT) + queried.long())
        next_td.set(keys.EMPTY_QUERY_COUNT, td.get(keys.EMPTY_QUERY_COUNT) + (queried & empty).long())
        next_td.set(keys.EMPTY_VISIT_COUNT, td.get(keys.EMPTY_VISIT_COUNT) + (moved & empty).long())
        uncertain = next_td.get(keys.UNCERTAIN_CELL, None)
        count = td.get(keys.UNCERTAIN_QUERY_COUNT)
        next_td.set(keys.UNCERTAIN_QUERY_COUNT, count if uncertain is None else count + (ok & uncertain).long())
        if fail.any():
            f = fail.unsqueeze(-1)
            next_td.set(keys.TERMINATED, next_td.get(keys.TERMINATED) | f)
            next_td.set(keys.DONE, next_td.get(keys.DONE) | f)
        return next_td

    def _reset(self, tensordict, tensordict_reset):
        labels = tensordict_reset.get(keys.LABELS)
        b, p = labels.shape
        null = torch.zeros(b, p + 1)
        null[:, -1] = 1.0
        tensordict_reset.set(keys.EVIDENCE, null)
        tensordict_reset.set(keys.QUERIED, torch.zeros(b, dtype=torch.bool))
        tensordict_reset.set(keys.QUERY_FAILED, torch.zeros(b, dtype=torch.bool))
        for k in _COUNTERS:
            tensordict_reset.set(k, torch.zeros(b, dtype=torch.long))
        return tensordict_reset

    def _replace_action(self, td, replace: torch.Tensor):
        if self.noop_action is not None and replace.any():
            action = td.get(keys.ACTION)
            td.set(keys.ACTION, torch.where(replace, torch.full_like(action, self.noop_action), action))
        return td

    # -- checks of the stack (run when it is built: _util.check_when_stacked, and by the spec methods) --
    def set_container(self, container) -> None:
        super().set_container(container)
        check_when_stacked(self)

    def _check_observation_spec(self, observation_spec: Composite) -> None:
        """``labels`` (bool) and the detector's ``detector_output`` must be there, the belief not yet."""
        who = type(self).__name__
        labels = check_labels(observation_spec, who)
        out = observation_spec.get(keys.DETECTOR_OUTPUT, None)
        if out is None:
            raise ValueError(
                f"{who} reads {keys.DETECTOR_OUTPUT!r} (the event detector's output O), which the env below it "
                f"does not write: put an EventDetector before it; the order is {STACK_ORDER}"
            )
        if out.shape[-1] != labels.shape[-1] + 1:
            raise ValueError(
                f"{who}: {keys.DETECTOR_OUTPUT!r} has {out.shape[-1]} columns, expected one per proposition of "
                f"{keys.LABELS!r} plus the null proposition ({labels.shape[-1] + 1}): give the EventDetector the "
                f"env's proposition names"
            )
        if observation_spec.get(keys.EVIDENCE, None) is not None:
            raise ValueError(f"{who}: the env below it already has {keys.EVIDENCE!r} from a query transform: use "
                             f"one query transform per stack; the order is {STACK_ORDER}")
        check_not_yet(observation_spec, keys.BELIEF_WEIGHTS, who, "BeliefProgression")

    def _check_action_spec(self, action_spec: Composite) -> None:
        """``n_moves`` and ``noop_action`` must be actions of the base env (a categorical ``action``)."""
        who = type(self).__name__
        if action_spec.get(keys.QUERY, None) is not None:
            raise ValueError(f"{who}: the env below it already has a {keys.QUERY!r} action: use one query "
                             f"transform per stack; the order is {STACK_ORDER}")
        if self.n_moves is None:
            return
        base = action_spec.get(keys.ACTION, None)
        if not isinstance(base, Categorical) or isinstance(base, MultiCategorical):
            raise ValueError(
                f"{who}(n_moves={self.n_moves}, noop_action={self.noop_action}) replaces the base env's "
                f"{keys.ACTION!r} by an index, so that action must be Categorical (one index per step), but the "
                f"env below has {type(base).__name__ if base is not None else 'no such action'}: use an env "
                f"with a categorical action (GymEnv(..., categorical_action_encoding=True)), or "
                f"n_moves=None and noop_action=None to leave the action alone"
            )
        n = base.space.n
        if self.n_moves > n or not 0 <= self.noop_action < n:
            no_noop = ("; for an env without a no-op pass n_moves=None and noop_action=None"
                       if isinstance(self, QueryTurns) else "")
            raise ValueError(
                f"{who}(n_moves={self.n_moves}, noop_action={self.noop_action}) does not fit the base env's "
                f"{n} actions (0..{n - 1}): n_moves is how many of them the policy may choose (moves "
                f"0..n_moves-1, at most {n}) and noop_action the one that leaves the agent in place (< {n})"
                f"{no_noop}"
            )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._check_observation_spec(observation_spec)
        shape = observation_spec.shape
        n = observation_spec[keys.LABELS].shape[-1] + 1
        observation_spec[keys.EVIDENCE] = Unbounded(shape=(*shape, n), dtype=torch.float32)
        observation_spec[keys.QUERIED] = Binary(n=None, shape=shape, dtype=torch.bool)
        observation_spec[keys.QUERY_FAILED] = Binary(n=None, shape=shape, dtype=torch.bool)
        for k in _COUNTERS:
            observation_spec[k] = Unbounded(shape=shape, dtype=torch.int64)
        return observation_spec

    def get_extra_state(self):
        return {"generator": self.generator.get_state()}

    def set_extra_state(self, state):
        self.generator.set_state(state["generator"])


class QueryTurns(_QueryBase):
    """Alternating move / query steps (LAQBL), or with ``query_policy=False`` the regular-query baseline.

    Args:
        n_moves: moves exposed to the action policy (grid: 4); ``None`` keeps the base env's action spec.
        noop_action: the base env's action that leaves the agent in place (grid: 4, *stay*).
        query_failure_prob: probability that a query on an empty cell ends the episode. The default 0
            is this building block's neutral one; the method stacks pass the paper's 0.1
            (:class:`~laqbl_rl.env_options.EnvOptions`).
        query_policy: ``True`` adds the ``query`` action; ``False`` queries on every query step.
        seed: seed of the failure draws.
    """

    def __init__(self, n_moves: int | None = 4, noop_action: int | None = 4, query_failure_prob: float = 0.0,
                 query_policy: bool = True, seed: int | None = None):
        super().__init__(n_moves=n_moves, noop_action=noop_action, query_failure_prob=query_failure_prob,
                         seed=seed)
        self.query_policy = query_policy
        self.out_keys = [*self.out_keys, keys.PHASE]

    def _inv_call(self, tensordict):
        return self._replace_action(tensordict, tensordict.get(keys.PHASE) == QUERY_PHASE)

    def _step(self, tensordict, next_tensordict):
        phase = tensordict.get(keys.PHASE)
        on_query = phase == QUERY_PHASE
        if self.query_policy:
            queried = on_query & (tensordict.get(keys.QUERY) == 1)
        else:
            queried = on_query
        next_tensordict.set(keys.PHASE, torch.where(on_query, MOVE_PHASE, QUERY_PHASE))  # the turns alternate
        return self._finish_step(tensordict, next_tensordict, queried, moved=~on_query)

    def _reset(self, tensordict, tensordict_reset):
        tensordict_reset = super()._reset(tensordict, tensordict_reset)
        b = tensordict_reset.get(keys.LABELS).shape[0]
        tensordict_reset.set(keys.PHASE, torch.full((b,), MOVE_PHASE, dtype=torch.long))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec = super().transform_observation_spec(observation_spec)
        observation_spec[keys.PHASE] = Categorical(2, shape=observation_spec.shape, dtype=torch.int64)
        return observation_spec

    def transform_action_spec(self, action_spec: Composite) -> Composite:
        self._check_action_spec(action_spec)
        shape = action_spec.shape
        if self.n_moves is not None:
            action_spec[keys.ACTION] = Categorical(self.n_moves, shape=shape, dtype=torch.int64)
        if self.query_policy:
            action_spec[keys.QUERY] = Categorical(N_QUERY_DECISIONS, shape=shape, dtype=torch.int64)
        return action_spec


class QueryAsAction(_QueryBase):
    """The *query action* baseline: action ``n_moves`` means "query"; the agent stays for that step.

    Args:
        n_moves: the moves of the base env (grid: 4); the exposed action space has ``n_moves + 1``.
        noop_action: what the base env receives for a query (grid: 4, *stay*).
        query_failure_prob, seed: as :class:`QueryTurns` (default 0: no query failure).
    """

    def __init__(self, n_moves: int = 4, noop_action: int = 4, query_failure_prob: float = 0.0,
                 seed: int | None = None):
        if n_moves is None or noop_action is None:
            raise ValueError("QueryAsAction needs n_moves and noop_action (its query action makes the agent stay, "
                             "so the base env needs a no-op action); for an env without one use "
                             "QueryTurns(n_moves=None, noop_action=None)")
        super().__init__(n_moves=n_moves, noop_action=noop_action, query_failure_prob=query_failure_prob,
                         seed=seed)

    def _inv_call(self, tensordict):
        queried = tensordict.get(keys.ACTION) == self.n_moves
        # remember the decision for _step, which sees the data after the action was replaced
        tensordict.set(_QUERY_REQUESTED, queried)
        return self._replace_action(tensordict, queried)

    def _step(self, tensordict, next_tensordict):
        queried = tensordict.get(_QUERY_REQUESTED)
        return self._finish_step(tensordict, next_tensordict, queried, moved=~queried)

    def transform_action_spec(self, action_spec: Composite) -> Composite:
        self._check_action_spec(action_spec)
        action_spec[keys.ACTION] = Categorical(self.n_moves + 1, shape=action_spec.shape, dtype=torch.int64)
        return action_spec
