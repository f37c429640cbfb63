"""Factories that return the full transform stack for a method (paper Section V.B.3's comparisons).

=================  ===========================================================================================
method             stack on the base env
=================  ===========================================================================================
``ours``           EventDetector -> QueryTurns (query policy) -> BeliefProgression (belief, Eq. 2)      LAQBL
``ltl2action``     EventDetector -> QueryTurns (query policy) -> BeliefProgression(most_likely=True)
``regular_query``  EventDetector -> QueryTurns(query_policy=False) -> BeliefProgression (belief)
``query_action``   EventDetector -> QueryAsAction (5 actions: 4 moves + query) -> BeliefProgression (belief)
=================  ===========================================================================================
"""

from __future__ import annotations

from torchrl.envs import Compose, EnvBase, TransformedEnv

from ..ltl.samplers import GridTaskSampler, TaskSampler, make_sampler
from ..transforms import BeliefProgression, EventDetector, QueryAsAction, QueryTurns
from .grid import GridLTLEnv

__all__ = ["METHODS", "make_grid_env", "resolve_sampler", "stack_transforms"]

METHODS = ("ours", "ltl2action", "regular_query", "query_action")


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")


def resolve_sampler(task_sampler: TaskSampler | str | None, default: TaskSampler, propositions,
                    depth) -> TaskSampler:
    """``None`` or ``"grid"``: the env's own task space ``default``; another id: :func:`make_sampler`;
    a sampler: itself."""
    if task_sampler is None or task_sampler == "grid":
        return default
    if isinstance(task_sampler, str):
        return make_sampler(task_sampler, propositions, depth)
    return task_sampler


def stack_transforms(base_env: EnvBase, method: str, seed: int, *, propositions, uncertain_groups,
                     task_sampler: TaskSampler, n_moves: int, noop_action: int, detector: str = "expert_beginner",
                     p_expert: float = 0.5, p_high: float = 0.95, p_low: float = 0.5,
                     query_failure_prob: float = 0.1, bonus: float = 0.4, max_support: int = 8,
                     max_nodes: int = 64) -> TransformedEnv:
    """Put a method's transforms on any env that writes ``labels`` (used by the grid and pipe factories)."""
    _check_method(method)
    detector_t = EventDetector(propositions, uncertain_groups, kind=detector, p_expert=p_expert, p_high=p_high,
                               p_low=p_low, seed=seed * 7919 + 1)
    if method == "query_action":
        query_t = QueryAsAction(n_moves, noop_action, query_failure_prob, seed=seed * 7919 + 2)
    else:
        query_t = QueryTurns(n_moves, noop_action, query_failure_prob, query_policy=method != "regular_query",
                             seed=seed * 7919 + 2)
    belief_t = BeliefProgression(propositions, task_sampler, bonus=bonus, max_support=max_support,
                                 max_nodes=max_nodes, most_likely=method == "ltl2action", seed=seed * 7919 + 3)
    return TransformedEnv(base_env, Compose(detector_t, query_t, belief_t))


def make_grid_env(num_envs: int = 1, method: str = "ours", seed: int = 0, *, depth="2-4",
                  task_sampler: TaskSampler | str | None = None, detector: str = "expert_beginner",
                  p_expert: float = 0.5, p_high: float = 0.95, p_low: float = 0.5,
                  query_failure_prob: float = 0.1, bonus: float = 0.4, max_support: int = 8,
                  max_nodes: int = 64, max_steps: int = 200, new_map_each_episode: bool = False,
                  map_seed: int | None = None) -> TransformedEnv:
    """The 7x7 grid world with the full stack of ``method`` (defaults: the paper's Section V.B setting).

    Args:
        num_envs: B, the batch of envs stepped together.
        method: one of :data:`METHODS`.
        seed: seeds the base env (map unless ``map_seed`` is given, ab draws) and each transform.
        depth: task depth range for the paper's task space ("2-4" training, 5 out of distribution).
        task_sampler: a sampler, a sampler id for :func:`~laqbl_rl.ltl.samplers.make_sampler`
            (``"grid"``, ``"section_va"``, ``"Until_1_3_1_2"``, ...) or ``None`` for the paper's grid tasks.
        detector, p_expert, p_high, p_low: the event detector (:class:`~laqbl_rl.transforms.EventDetector`).
        query_failure_prob: probability that a query on an empty cell ends the episode (paper 0.1).
        bonus: r~ (paper 0.4).
        max_support, max_nodes: K and N of the belief tensors.
        max_steps: episode length in env steps, move and query steps alike (paper 200).
        new_map_each_episode: draw a new map at every reset instead of one map per seed.
        map_seed: seed of the map alone (evaluation uses the training map with fresh episode seeds).
    """
    _check_method(method)
    base = GridLTLEnv(num_envs=num_envs, seed=seed, max_steps=max_steps, new_map_each_episode=new_map_each_episode,
                      map_seed=map_seed)
    props = GridLTLEnv.propositions
    sampler = resolve_sampler(task_sampler, GridTaskSampler(depth=depth, others=props[2:]), props, depth)
    return stack_transforms(base, method, seed, propositions=props, uncertain_groups=GridLTLEnv.uncertain_groups,
                            task_sampler=sampler, n_moves=4, noop_action=4, detector=detector, p_expert=p_expert,
                            p_high=p_high, p_low=p_low, query_failure_prob=query_failure_prob, bonus=bonus,
                            max_support=max_support, max_nodes=max_nodes)
