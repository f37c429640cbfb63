"""``BeliefProgression``: the belief over possible LTLs as a TorchRL transform (paper Section IV.A,
Eq. 2; reward R_b of Eq. 3 with the bonus r~ of Section V.B.1).

It keeps, per environment, one :class:`laqbl_rl.belief.EpisodeBelief` (the belief, the hidden truth
progression and the reward semantics, which live there and only there) and writes:

=========================  ==================  =========================================================
key                        shape / dtype       meaning
=========================  ==================  =========================================================
``belief_tokens``          [B,K,N] int16       the K support formulas as graphs (``laqbl_rl.graphs``)
``belief_parents``         [B,K,N] int16
``belief_edge_types``      [B,K,N] int8
``belief_weights``         [B,K] float32       b(psi) per slot, 0 on empty slots; sums to 1
``belief_mask``            [B,K] bool          which slots hold a formula
``truth_slot``             [B,K] bool          the slot holding psi_truth (at most one True; none where
                                               the support lacks it: the K cap, or LTL2Action's single
                                               branch after a wrong most-likely reading). Privileged
                                               (the hidden truth): for a critic in training only
``reward``                 [B,1] float32       R_b + r~ on the terminating step (added to the base's)
``terminated``, ``done``   [B,1] bool          OR-ed with the belief being decided
``success``                [B] bool            the episode ended with psi_truth = true
``completed_uncertain``    [B] bool            it ended with a belief branch completing the uncertain disjunct
``truth_uncertain``        [B] bool            the truth completed it (r~ paid)
``pruned_mass``            [B] float32         belief mass dropped by the K cap this episode
``completed_weight``       [B] float32         on the terminating step: the belief of the branches that
                                               became true (< 1: the agent ended its episode on a
                                               branch it only partly believed; 0 on other steps)
``task_index``             [B] int64           the episode's task among the sampler's fixed ``tasks``
                                               (``grid_subset_<n>``, ``fig4``: 0 .. n-1); -1 where the
                                               sampler has none (``grid``)
=========================  ==================  =========================================================

Inputs: ``evidence`` (what reaches the belief, from a query transform), falling back to
``detector_output`` (queried every step) and then to ``labels`` (a perfect detector); ``queried``
(default: every step) and ``labels`` for the truth progression.

Variants: ``most_likely=False`` is LAQBL's belief; ``most_likely=True`` is the LTL2Action baseline
(the support is the single most likely progression; K = 1 slot is written).

The tasks come from ``task_sampler`` (a :data:`laqbl_rl.ltl.samplers.TaskSampler`) with this transform's
own seeded :class:`random.Random` (a sampler of fixed tasks through its ``draw_index``, which also gives
``task_index``). The per-env state round-trips through ``state_dict()``.
"""

from __future__ import annotations

import random
from collections.abc import Sequence

import torch
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from .. import keys
from ..belief import DEFAULT_MAX_SUPPORT, EMPTY, EpisodeBelief, annealed_bonus
from ..graphs import FormulaGraphEncoder
from ..ltl import progress
from ..ltl.samplers import GridTaskSampler, TaskSampler
from ._util import check_labels, check_when_stacked, reset_mask

__all__ = ["BeliefProgression", "belief_transform_of"]

_BOOL_OUT = (keys.SUCCESS, keys.COMPLETED_UNCERTAIN, keys.TRUTH_UNCERTAIN)


def belief_transform_of(env, needed_by: str | None = None):
    """The :class:`BeliefProgression` of the env stack ``env`` (a ``TransformedEnv``; the first, a stack has one),
    or ``None`` where it has none; with ``needed_by`` (who asks), a ``ValueError`` that names it instead."""
    found = next((t for t in getattr(env, "transform", ()) if isinstance(t, BeliefProgression)), None)
    if found is None and needed_by is not None:
        raise ValueError(f"{needed_by} needs an env stack with a BeliefProgression transform; "
                         f"{type(env).__name__} has none (build it with make_grid_env or make_pipe_env)")
    return found


def _check_batched(labels, propositions) -> None:
    if labels.ndim != 2 or labels.shape[-1] != len(propositions):
        raise ValueError(
            f"labels must be [B, {len(propositions)}] (a batched env and one column per proposition), got "
            f"{tuple(labels.shape)}; wrap an unbatched env in torchrl.envs.SerialEnv(1, make_env)"
        )


class BeliefProgression(Transform):
    """Belief over possible LTLs, truth progression, reward and termination (module docstring).

    Args:
        propositions: the env's proposition names (columns of ``labels``).
        task_sampler: draws a :class:`~laqbl_rl.ltl.samplers.Task` per episode (default: the paper's grid tasks).
        bonus: r~ (paper 0.4).
        bonus_start, bonus_anneal_frames: the bonus schedule (beyond the paper;
            :func:`~laqbl_rl.belief.annealed_bonus`): an episode reset after ``f`` frames pays r~ annealed
            linearly from ``bonus_start`` to ``bonus`` over ``bonus_anneal_frames`` frames. The transform
            counts the frames it steps (``frames``: batch size per step) from ``frames_done`` (a resumed
            run's), so the schedule holds in a collector's worker process too. ``None``: ``bonus`` always.
        max_support: K, the belief's support cap (default 8).
        max_nodes: N, the node cap of one formula graph (default 64); must be at least the sampler's
            ``max_formula_size()`` where it has one (the samplers of :mod:`laqbl_rl.ltl.samplers` do).
        most_likely: the LTL2Action baseline's most-likely progression instead of the belief.
        seed: seed of the task draws and of most-likely tie breaks.
        light_query_veto: beyond the paper, a diagnostic scaffold (0: off, the paper's semantics): a certain
            reading (one proposition at O = 1) that would make a branch of belief below this value ``true``
            while the heaviest branch does not (:meth:`~laqbl_rl.belief.Belief.completes_light_branch_only`)
            is void: the belief and the truth progress by the empty set, as if not queried. ``vetoes``
            counts them. No effect with ``most_likely`` (one branch).
    """

    def __init__(self, propositions: Sequence[str], task_sampler: TaskSampler | None = None, bonus: float = 0.4,
                 max_support: int = DEFAULT_MAX_SUPPORT, max_nodes: int = 64, most_likely: bool = False,
                 seed: int | None = None, bonus_start: float | None = None, bonus_anneal_frames: int = 0,
                 frames_done: int = 0, light_query_veto: float = 0.0):
        # every key it writes (the module docstring's table), as TorchRL transforms declare them
        super().__init__(in_keys=[keys.EVIDENCE, keys.LABELS],
                         out_keys=[keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES, keys.BELIEF_WEIGHTS,
                                   keys.BELIEF_MASK, keys.TRUTH_SLOT, keys.PRUNED_MASS, *_BOOL_OUT,
                                   keys.COMPLETED_WEIGHT, keys.TASK_INDEX, keys.REWARD, keys.TERMINATED,
                                   keys.DONE])
        if max_support < 1:
            raise ValueError(f"max_support (K) must be >= 1, got {max_support}")
        self.propositions = tuple(propositions)
        self.task_sampler = task_sampler or GridTaskSampler()
        self.bonus = float(bonus)
        if bonus_start is not None and (bonus_start < 0 or bonus_anneal_frames < 1):
            raise ValueError(f"bonus_start={bonus_start} needs bonus_start >= 0 and bonus_anneal_frames >= 1 (the "
                             f"frames over which r~ goes from bonus_start to bonus), got {bonus_anneal_frames}")
        self.bonus_start = None if bonus_start is None else float(bonus_start)
        self.bonus_anneal_frames = int(bonus_anneal_frames)
        self.frames = int(frames_done)
        if not 0.0 <= light_query_veto <= 1.0:
            raise ValueError(f"light_query_veto must be in [0, 1] (a belief weight; 0: off), got {light_query_veto}")
        self.light_query_veto = float(light_query_veto)
        self.vetoes = 0  #: readings voided by light_query_veto so far
        self.most_likely = bool(most_likely)
        self.slots = 1 if most_likely else int(max_support)
        self.max_support = int(max_support)
        self.encoder = FormulaGraphEncoder(self.propositions, max_nodes=max_nodes)
        self.max_nodes = max_nodes
        # every formula the belief holds is encoded in max_nodes nodes: check that the sampler's largest fits
        size_of = getattr(self.task_sampler, "max_formula_size", None)
        largest = size_of() if callable(size_of) else 0
        if largest > max_nodes:
            raise ValueError(
                f"max_nodes={max_nodes} is too small for the task sampler {type(self.task_sampler).__name__}: its "
                f"largest formula (a task, or what progression makes of one) has {largest} nodes, and each "
                f"formula of the belief is a graph of at most max_nodes nodes; pass max_nodes={largest} or "
                f"more (env.max_nodes in a training config)"
            )
        self.rng = random.Random(0 if seed is None else int(seed))
        self._sigma = [frozenset((p,)) for p in self.propositions] + [EMPTY]  # sigma^p per column of O
        self.episodes: list[EpisodeBelief] = []
        self._stable: list[bool] = []  # per env: belief and truth unchanged by null progression
        self._belief_buffers: dict[str, torch.Tensor] = {}

    # -- state per env -----------------------------------------------------------------------------
    def _allocate(self, b: int) -> None:
        k, n = self.slots, self.max_nodes
        self._belief_buffers = {
            keys.BELIEF_TOKENS: torch.zeros(b, k, n, dtype=torch.int16),
            keys.BELIEF_PARENTS: torch.full((b, k, n), -1, dtype=torch.int16),
            keys.BELIEF_EDGE_TYPES: torch.zeros(b, k, n, dtype=torch.int8),
            keys.BELIEF_WEIGHTS: torch.zeros(b, k),
            keys.BELIEF_MASK: torch.zeros(b, k, dtype=torch.bool),
            keys.TRUTH_SLOT: torch.zeros(b, k, dtype=torch.bool),
        }
        self._pruned = torch.zeros(b)
        self._task_index = torch.full((b,), -1, dtype=torch.int64)
        self.episodes = [None] * b  # type: ignore[list-item]
        self._stable = [False] * b

    def _slot_order(self, belief) -> list:
        """``[(psi, b(psi))]`` in slot order: branches sharing psi merged, by decreasing belief, ties by text
        (the text, which costs a rendering of each formula, only where two weights tie), at most K."""
        items = sorted(belief.formulas().items(), key=lambda t: -t[1])
        if any(a[1] == b[1] for a, b in zip(items, items[1:])):
            items.sort(key=lambda t: (-t[1], str(t[0])))
        return items[: self.slots]

    def _mark_truth(self, i: int, formulas: list | None = None) -> None:
        """Write env i's ``truth_slot`` row: which filled slot holds psi_truth. ``formulas``: the slots' formulas
        in slot order (default: from the belief, :meth:`_slot_order`)."""
        if formulas is None:
            formulas = [f for f, _w in self._slot_order(self.episodes[i].belief)]
        row = self._belief_buffers[keys.TRUTH_SLOT][i]
        row.zero_()
        truth = self.episodes[i].truth
        for s, f in enumerate(formulas):
            if f is truth:  # interned formulas: equality is identity
                row[s] = True
                break

    def _encode_row(self, i: int) -> None:
        """Write env i's belief into the buffers (slots sorted by decreasing belief)."""
        buf = self._belief_buffers
        tok, par, edg = buf[keys.BELIEF_TOKENS][i], buf[keys.BELIEF_PARENTS][i], buf[keys.BELIEF_EDGE_TYPES][i]
        weights = buf[keys.BELIEF_WEIGHTS][i]
        mask = buf[keys.BELIEF_MASK][i]
        belief = self.episodes[i].belief
        # the order is a function of the belief (_slot_order)
        items = self._slot_order(belief)
        tok.zero_()
        par.fill_(-1)
        edg.zero_()
        weights.zero_()
        mask.zero_()
        for s, (f, w) in enumerate(items):
            self.encoder.encode_into(f, tok[s], par[s], edg[s])
            weights[s] = w
            mask[s] = True
        self._pruned[i] = belief.pruned_mass
        self._mark_truth(i, [f for f, _w in items])

    def _write(self, td) -> None:
        # the belief is kept on the CPU (Python-side state); its tensors go out on the data's device
        device = td.get(keys.LABELS).device
        for k, v in self._belief_buffers.items():
            td.set(k, v.to(device, copy=True))
        td.set(keys.PRUNED_MASS, self._pruned.to(device, copy=True))
        td.set(keys.TASK_INDEX, self._task_index.to(device, copy=True))

    # -- TorchRL hooks -----------------------------------------------------------------------------
    def _reset(self, tensordict, tensordict_reset):
        b = tensordict_reset.batch_size[0]
        if len(self.episodes) != b:
            self._allocate(b)
        mask = reset_mask(tensordict, b, self)
        draw_index = getattr(self.task_sampler, "draw_index", None)  # a sampler of fixed tasks
        for i in mask.nonzero().squeeze(-1).tolist():
            if draw_index is None:
                task, self._task_index[i] = self.task_sampler(self.rng), -1
            else:
                k = draw_index(self.rng)
                task, self._task_index[i] = self.task_sampler.tasks[k], k
            self.encoder.vocabulary.check(task.formula)
            self.episodes[i] = EpisodeBelief(task, self.current_bonus, self.max_support, self.most_likely)
            self._stable[i] = False
            self._encode_row(i)
        self._write(tensordict_reset)
        z = torch.zeros(b, dtype=torch.bool)
        for k in _BOOL_OUT:
            tensordict_reset.set(k, z.clone())
        tensordict_reset.set(keys.COMPLETED_WEIGHT, torch.zeros(b))
        return tensordict_reset

    @property
    def current_bonus(self) -> float:
        """The r~ an episode reset now pays (``bonus`` unless a schedule is set)."""
        return annealed_bonus(self.frames, self.bonus, self.bonus_start, self.bonus_anneal_frames)

    def _step(self, tensordict, next_tensordict):
        labels = next_tensordict.get(keys.LABELS)
        _check_batched(labels, self.propositions)
        b, n_props = labels.shape
        self.frames += b
        evidence = next_tensordict.get(keys.EVIDENCE, None)
        if evidence is None:
            evidence = next_tensordict.get(keys.DETECTOR_OUTPUT, None)
        if evidence is None:  # no detector in the stack: the labeling function itself
            evidence = torch.cat([labels.float(), (~labels.any(-1, keepdim=True)).float()], -1)
        queried = next_tensordict.get(keys.QUERIED, None)
        if queried is None:
            queried = torch.ones(b, dtype=torch.bool)
        is_null = evidence[:, n_props] >= 1.0
        stable_t = torch.tensor(self._stable, dtype=torch.bool)
        todo = (~(is_null & stable_t)).nonzero().squeeze(-1).tolist()

        ended: list[tuple] = []  # (env, reward, success, completed_u, truth_u, completed_weight)
        if todo:
            ev_rows = evidence[todo].tolist()
            truth_rows = (labels[todo] & queried[todo].unsqueeze(-1)).tolist()
            sigma, props = self._sigma, self.propositions
            stable = self._stable
            for j, i in enumerate(todo):
                ev = [(sigma[c], o) for c, o in enumerate(ev_rows[j]) if o > 0.0]
                truth = frozenset(props[c] for c, t in enumerate(truth_rows[j]) if t)
                ep = self.episodes[i]
                if (self.light_query_veto > 0.0 and len(ev) == 1 and ev[0][0] is not EMPTY and ev[0][1] >= 1.0
                        and ep.belief.completes_light_branch_only(ev[0][0], self.light_query_veto)):
                    ev, truth = [(EMPTY, 1.0)], EMPTY
                    self.vetoes += 1
                truth_before = ep.truth
                out = ep.step(ev, truth, self.rng)
                if out.changed:
                    self._encode_row(i)
                elif ep.truth is not truth_before:  # the truth moved on, the belief not (a null reading of an event)
                    self._mark_truth(i)
                # a null step that changed nothing: skip this env on null steps until evidence arrives
                stable[i] = (len(ev) == 1 and ev[0][0] is EMPTY and not out.changed and not truth
                             and progress(ep.truth, EMPTY) is ep.truth
                             and progress(ep.truth_u, EMPTY) is ep.truth_u)
                if out.terminated:
                    ended.append((i, out.reward, out.success, out.completed_uncertain, out.truth_uncertain,
                                  out.completed_weight))
        self._write(next_tensordict)
        device = labels.device  # outputs on the data's device, as TorchRL's transforms do
        reward = torch.zeros(b, 1)
        term = torch.zeros(b, 1, dtype=torch.bool)
        flags = {k: torch.zeros(b, dtype=torch.bool) for k in _BOOL_OUT}
        completed_weight = torch.zeros(b)
        if ended:
            idx = torch.tensor([e[0] for e in ended])
            reward[idx, 0] = torch.tensor([e[1] for e in ended])
            term[idx] = True
            for n, k in enumerate(_BOOL_OUT):  # SUCCESS, COMPLETED_UNCERTAIN, TRUTH_UNCERTAIN
                flags[k][idx] = torch.tensor([e[2 + n] for e in ended])
            completed_weight[idx] = torch.tensor([e[5] for e in ended], dtype=torch.float32)
        reward, term, completed_weight = reward.to(device), term.to(device), completed_weight.to(device)
        flags = {k: v.to(device) for k, v in flags.items()}
        r = next_tensordict.get(keys.REWARD, None)
        next_tensordict.set(keys.REWARD, reward if r is None else r + reward)
        next_tensordict.set(keys.TERMINATED, next_tensordict.get(keys.TERMINATED) | term)
        next_tensordict.set(keys.DONE, next_tensordict.get(keys.DONE) | term)
        for k in _BOOL_OUT:
            next_tensordict.set(k, flags[k])
        next_tensordict.set(keys.COMPLETED_WEIGHT, completed_weight)
        return next_tensordict

    # -- specs -------------------------------------------------------------------------------------
    def set_container(self, container) -> None:
        super().set_container(container)
        check_when_stacked(self)  # a wrong stack fails when it is built (_util.check_when_stacked)

    def _check_observation_spec(self, observation_spec: Composite) -> None:
        """``labels`` (bool, one column per proposition); the evidence (or detector output) over P + null."""
        check_labels(observation_spec, "BeliefProgression", len(self.propositions))
        if observation_spec.get(keys.BELIEF_WEIGHTS, None) is not None:
            raise ValueError("BeliefProgression: the env below it already has a belief: use one per stack")
        for key in (keys.EVIDENCE, keys.DETECTOR_OUTPUT):
            spec = observation_spec.get(key, None)
            if spec is not None and spec.shape[-1] != len(self.propositions) + 1:
                raise ValueError(
                    f"BeliefProgression: {key!r} has {spec.shape[-1]} columns, expected one per proposition plus "
                    f"the null proposition ({len(self.propositions) + 1}): give the EventDetector and "
                    f"BeliefProgression the same proposition names"
                )

    def _check_action_spec(self, action_spec: Composite) -> None:
        pass

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._check_observation_spec(observation_spec)
        shape = observation_spec.shape
        k, n = self.slots, self.max_nodes
        vocab = len(self.propositions) + 10
        observation_spec[keys.BELIEF_TOKENS] = Bounded(0, vocab - 1, shape=(*shape, k, n), dtype=torch.int16)
        observation_spec[keys.BELIEF_PARENTS] = Bounded(-1, n - 1, shape=(*shape, k, n), dtype=torch.int16)
        observation_spec[keys.BELIEF_EDGE_TYPES] = Bounded(0, 3, shape=(*shape, k, n), dtype=torch.int8)
        observation_spec[keys.BELIEF_WEIGHTS] = Bounded(0.0, 1.0, shape=(*shape, k), dtype=torch.float32)
        observation_spec[keys.BELIEF_MASK] = Binary(n=None, shape=(*shape, k), dtype=torch.bool)
        observation_spec[keys.TRUTH_SLOT] = Binary(n=None, shape=(*shape, k), dtype=torch.bool)
        observation_spec[keys.PRUNED_MASS] = Bounded(0.0, 1.0, shape=shape, dtype=torch.float32)
        observation_spec[keys.COMPLETED_WEIGHT] = Bounded(0.0, 1.0, shape=shape, dtype=torch.float32)
        observation_spec[keys.TASK_INDEX] = Unbounded(shape=shape, dtype=torch.int64)
        for key in _BOOL_OUT:
            observation_spec[key] = Binary(n=None, shape=shape, dtype=torch.bool)
        return observation_spec

    # -- persistence -------------------------------------------------------------------------------
    def get_extra_state(self):
        return {
            "episodes": [None if e is None else e.to_state() for e in self.episodes],
            "rng": self.rng.getstate(),
            "buffers": {k: v.clone() for k, v in self._belief_buffers.items()},
            "pruned": None if getattr(self, "_pruned", None) is None else self._pruned.clone(),
            "task_index": None if getattr(self, "_task_index", None) is None else self._task_index.clone(),
        }

    def set_extra_state(self, state):
        self.episodes = [None if s is None else EpisodeBelief.from_state(s) for s in state["episodes"]]
        self._stable = [False] * len(self.episodes)
        self.rng.setstate(state["rng"])
        self._belief_buffers = {k: v.clone() for k, v in state["buffers"].items()}
        if state["pruned"] is not None:
            self._pruned = state["pruned"].clone()
        saved = state.get("task_index")  # None in a state saved before task_index existed: unknown (-1)
        self._task_index = (saved.clone() if saved is not None
                            else torch.full((len(self.episodes),), -1, dtype=torch.int64))
        if keys.TRUTH_SLOT not in self._belief_buffers and keys.BELIEF_MASK in self._belief_buffers:
            # a state saved before truth_slot existed: rebuild it from the episodes
            self._belief_buffers[keys.TRUTH_SLOT] = torch.zeros_like(self._belief_buffers[keys.BELIEF_MASK])
            for i, e in enumerate(self.episodes):
                if e is not None:
                    self._mark_truth(i)
