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

from ..env_options import EnvOptions, env_options
from ..ltl.samplers import GridTaskSampler, TaskSampler, make_sampler
from ..methods import METHODS, MethodSpec, method_spec
from ..transforms import BeliefProgression, EventDetector
from .cells import NUM_MOVES, STAY
from .grid import GridLTLEnv

__all__ = ["METHODS", "make_grid_env", "resolve_sampler", "stack_transforms"]


def resolve_sampler(task_sampler: TaskSampler | str | None, default: TaskSampler, propositions,
                    depth) -> TaskSampler:
    """``None`` or ``"grid"``: the env's own task space ``default``; another id: :func:`make_sampler`;
    a sampler: itself."""
    if task_sampler is None or task_sampler == "grid":
        return default
    if isinstance(task_sampler, str):
        return make_sampler(task_sampler, propositions, depth)
    return task_sampler


def stack_transforms(base_env: EnvBase, method: str | MethodSpec, seed: int, options: EnvOptions, *,
                     task_sampler: TaskSampler, detector: EventDetector | None = None,
                     frames_done: int = 0) -> TransformedEnv:
    """Put a method's transforms (:class:`~laqbl_rl.methods.MethodSpec`) on a cell-grid env (its
    ``propositions``, ``uncertain_groups``, moves ``0..NUM_MOVES-1`` and ``STAY``), with the settings
    ``options`` (used by the grid and pipe factories); ``detector``: a detector transform built by the
    caller (the pipe's ``cnn``) instead of ``EventDetector(kind=options.detector)``; ``frames_done``: the
    training frames before this env's first step (a resumed run's), where the bonus schedule starts."""
    spec = method_spec(method)
    if detector is None and options.detector == "cnn":
        raise ValueError("detector='cnn' (the learned camera detector) classifies the pipe env's hand-camera "
                         "images: use make_pipe_env(..., detector='cnn', detector_checkpoint=PATH)")
    detector_t = detector if detector is not None else EventDetector(
        base_env.propositions, base_env.uncertain_groups, kind=options.detector, p_expert=options.p_expert,
        p_high=options.p_high, p_low=options.p_low, seed=seed * 7919 + 1)
    query_t = spec.query_transform(NUM_MOVES, STAY, options.query_failure_prob, seed=seed * 7919 + 2)
    belief_t = BeliefProgression(base_env.propositions, task_sampler, bonus=options.bonus,
                                 max_support=options.max_support, max_nodes=options.max_nodes,
                                 most_likely=spec.most_likely, seed=seed * 7919 + 3,
                                 bonus_start=options.bonus_start, bonus_anneal_frames=options.bonus_anneal_frames,
                                 frames_done=frames_done, light_query_veto=options.light_query_veto)
    return TransformedEnv(base_env, Compose(detector_t, query_t, belief_t))


def make_grid_env(num_envs: int = 1, method: str = "ours", seed: int = 0, *, map_seed: int | None = None,
                  frames_done: int = 0, **options) -> TransformedEnv:
    """The 7x7 grid world with the full stack of ``method`` (defaults: the paper's Section V.B setting).

    Args:
        num_envs: B, the batch of envs stepped together.
        method: one of :data:`METHODS` (:mod:`laqbl_rl.methods`).
        seed: seeds the base env (map unless ``map_seed`` is given, ab draws) and each transform.
        map_seed: seed of the map alone (evaluation uses the training map with fresh episode seeds).
        frames_done: training frames already done (a resumed run's): where the bonus schedule starts.
        options: the fields of :class:`~laqbl_rl.env_options.EnvOptions` (``depth``, ``task_sampler``,
            ``detector``, ``p_expert``, ``p_high``, ``p_low``, ``query_failure_prob``, ``bonus``,
            ``max_support``, ``max_nodes``, ``max_steps``, ``new_map_each_episode``, ``random_start``,
            ``agent_centric``, ``near_uncertain_start``), defaults and
            meanings there; ``task_sampler`` may also be a sampler (``None``: the paper's grid tasks).
    """
    spec = method_spec(method)
    opts = env_options(EnvOptions, options, "make_grid_env")
    base = GridLTLEnv(num_envs=num_envs, seed=seed, max_steps=opts.max_steps,
                      new_map_each_episode=opts.new_map_each_episode, map_seed=map_seed,
                      random_start=opts.random_start, agent_centric=opts.agent_centric,
                      near_uncertain_start=opts.near_uncertain_start)
    props = GridLTLEnv.propositions
    sampler = resolve_sampler(opts.task_sampler, GridTaskSampler(depth=opts.depth, others=props[2:]), props,
                              opts.depth)
    return stack_transforms(base, spec, seed, opts, task_sampler=sampler, frames_done=frames_done)
