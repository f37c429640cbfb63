"""Policy maps (paper Fig. 5): what a trained agent would do on every cell of one grid map, for a belief
that we choose.

For a map and a belief, :func:`map_tensordict` builds one tensordict row per cell, the agent placed on that
cell, the belief written into the five ``belief_*`` entries; :func:`policy_map` runs the action policy
pi^a and the query policy pi^q on them. So the map shows pi^a's most likely move and pi^q's query
probability as functions of the agent's position, with the belief held fixed (the agent's position does
not change the belief; in an episode the belief changes only on steps that reach events).

=======================  ===================  ==============================================================
:class:`PolicyMap`       shape / dtype        meaning
=======================  ===================  ==============================================================
``move``                 int64 [R, C]         pi^a's most likely move per cell (0 up, 1 right, 2 down, 3 left)
``move_probs``           float32 [R, C, 4]    pi^a's probabilities of the 4 moves
``query_prob``           float32 [R, C]       pi^q's probability of querying (action 1); for ``query_action``
                                              the probability of its query action; NaN without one
                                              (``regular_query`` queries on every query step)
=======================  ===================  ==============================================================

Also: :func:`load_agent` (a checkpoint's env stack and trained models), :func:`fresh_agent` (the same
models untrained, initialised as the trainer does) and :func:`belief_after_query` (the belief after one
query with given detector output, by the project's own update, Eq. 2). Grid only: the pipe's observation
is a rendered image, which cannot be built for an arbitrary arm position here.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

from . import keys
from .belief import Belief
from .envs.cells import NUM_MOVES
from .envs.grid import agent_centric_view
from .graphs import FormulaGraphEncoder
from .ltl import Formula
from .ltl.samplers import Task
from .methods import MOVE_PHASE, QUERY_PHASE

__all__ = ["PolicyMap", "belief_after_query", "fresh_agent", "load_agent", "map_tensordict", "policy_map"]


def load_agent(path, num_envs: int, seed: int, **env_overrides):
    """A checkpoint's ``(cfg, env, models, frames)``: its config, its env stack with ``num_envs`` envs on
    the training map (``map_seed`` = the run's ``training_map_seed``: env.map_seed, else its seed) and
    episodes from ``seed`` (``env_overrides``: env settings, e.g. ``task_sampler="fig5"``), and its trained
    models (eval mode)."""
    from .training.build import build_models, make_env_for
    from .training.checkpoint import load_checkpoint, load_models
    from .training.config import from_dict

    state = load_checkpoint(path)
    cfg = from_dict(state["config"])
    env = make_env_for(cfg, num_envs, seed, map_seed=cfg.training_map_seed, **env_overrides)
    models = build_models(cfg, env)
    load_models(models, state, path)
    return cfg, env, models.eval(), int(state["frames"])


def fresh_agent(cfg, env):
    """The models of ``cfg`` before training, initialised as :func:`~laqbl_rl.training.train` does
    (``torch.manual_seed(cfg.seed)``, then the models), in eval mode."""
    from .training.build import build_models

    torch.manual_seed(cfg.seed)
    return build_models(cfg, env).eval()


def belief_after_query(task: Task, detector: dict[str, float], max_support: int = 8) -> dict[Formula, float]:
    """``{psi: b(psi)}`` after one query at the start of ``task`` with detector output ``detector``
    (``{"a": 0.8, "b": 0.2}``: O(p) per proposition, summing to 1), by :meth:`Belief.update` (Eq. 2)."""
    total = sum(detector.values())
    if not detector or abs(total - 1.0) > 1e-6 or min(detector.values()) < 0:
        raise ValueError(f"detector output must be probabilities over propositions summing to 1, got {detector}")
    belief = Belief(task.formula, task.uncertain, max_support)
    belief.update([(frozenset((p,)), float(o)) for p, o in detector.items() if o > 0])
    return belief.formulas()


def _grid_size(td: TensorDictBase) -> tuple[int, int]:
    obs = td.get(keys.OBSERVATION)
    if obs.ndim != 4 or not obs.is_floating_point():
        raise ValueError(f"policy maps need the grid env's observation float [B, 13, rows, cols], got "
                         f"{obs.dtype} {tuple(obs.shape)}: build the env with make_grid_env (the pipe's "
                         "camera image cannot be made for an arbitrary arm position)")
    return int(obs.shape[-2]), int(obs.shape[-1])


def map_tensordict(reset_td: TensorDictBase, propositions, belief: dict[Formula, float] | None = None,
                   agent_centric: bool = False) -> TensorDictBase:
    """One row per cell (row-major: row ``i`` = cell ``(i // cols, i % cols)``) from a grid env's reset
    output ``reset_td`` [B] (its first row is the template): the observation's agent channel (the last)
    one-hot on that cell, the event channels the template's; the belief ``belief`` (``{psi: b(psi)}``,
    ``None``: the template's) in the ``belief_*`` entries, slots ordered by decreasing belief as
    :class:`~laqbl_rl.transforms.BeliefProgression` orders them. With ``agent_centric`` (an env built with
    ``agent_centric=True``) each row's observation is that env's view from its cell
    (:func:`~laqbl_rl.envs.grid.agent_centric_view`); the template must then be a reset with the agent on the
    centre cell (the default start), where that view equals the fixed one: an agent-centric observation
    always shows the agent at the centre, so only a fixed-view template off the centre can be refused.
    Returns a new tensordict [rows * cols]."""
    rows, cols = _grid_size(reset_td)
    n = rows * cols
    td = reset_td[:1].expand(n).clone()
    obs = td.get(keys.OBSERVATION)
    if agent_centric:
        if obs[0, -1, rows // 2, cols // 2] != 1:  # agent_centric_view checks the map's shape itself
            raise ValueError("agent_centric=True needs a template with the agent at the centre "
                             "(reset the env without random_start)")
        obs.copy_(agent_centric_view(obs[:, :-1], torch.arange(n)))
    else:
        obs[:, -1] = torch.eye(n, dtype=obs.dtype).view(n, rows, cols)
    if belief is not None:
        tok, par, edg = (td.get(k) for k in (keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES))
        weights, mask = td.get(keys.BELIEF_WEIGHTS), td.get(keys.BELIEF_MASK)
        k_slots, n_nodes = tok.shape[-2:]
        items = sorted(belief.items(), key=lambda t: (-t[1], str(t[0])))
        if len(items) > k_slots:
            raise ValueError(f"the belief has {len(items)} formulas but the env stack holds {k_slots} slots (K): "
                             "the most-likely baseline (ltl2action) keeps one; give a belief of at most K formulas")
        enc = FormulaGraphEncoder(propositions, max_nodes=n_nodes)
        tok.zero_(), par.fill_(-1), edg.zero_(), weights.zero_(), mask.zero_()
        for s, (f, w) in enumerate(items):
            t, p, e = enc.encode(f)
            tok[:, s], par[:, s], edg[:, s] = t, p, e
            weights[:, s], mask[:, s] = float(w), True
    return td


@dataclass
class PolicyMap:
    """What :func:`policy_map` returns (shapes in the module docstring)."""

    move: torch.Tensor
    move_probs: torch.Tensor
    query_prob: torch.Tensor


@torch.no_grad()
def policy_map(models, td: TensorDictBase) -> PolicyMap:
    """Run ``models`` (a run's :class:`~laqbl_rl.training.build.AgentModels`) on the rows of
    :func:`map_tensordict`: pi^a on a move step (``phase`` 0), pi^q on a query step (``phase`` 1)."""
    rows, cols = _grid_size(td)
    ops = models.policies
    with set_interaction_type(InteractionType.DETERMINISTIC):
        moves_td = td.clone().set(keys.PHASE, torch.full(td.batch_size, MOVE_PHASE))
        logits = ops[keys.ACTION].get_policy_operator()(moves_td).get(f"{keys.ACTION}_logits")
        probs = logits.softmax(-1)
        if keys.QUERY in ops:
            query_td = td.clone().set(keys.PHASE, torch.full(td.batch_size, QUERY_PHASE))
            query = ops[keys.QUERY].get_policy_operator()(query_td).get(f"{keys.QUERY}_logits").softmax(-1)[:, 1]
        elif probs.shape[-1] > NUM_MOVES:  # query_action: the last action is "query"
            query = probs[:, NUM_MOVES]
        else:
            query = torch.full((rows * cols,), float("nan"))
    move_probs = probs[:, :NUM_MOVES] / probs[:, :NUM_MOVES].sum(-1, keepdim=True)  # query_action: 5 actions
    return PolicyMap(move_probs.argmax(-1).view(rows, cols), move_probs.view(rows, cols, NUM_MOVES).float(),
                     query.view(rows, cols).float())
