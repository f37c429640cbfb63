"""``make_pipe_env``: the piping-inspection env (:class:`~laqbl_rl.envs.pipe.PipeLTLEnv`) with a method's
full transform stack (the same stacks as the grid: :func:`~laqbl_rl.envs.factory.stack_transforms`)."""

from __future__ import annotations

from torchrl.envs import TransformedEnv

from ..ltl.samplers import GridTaskSampler, TaskSampler
from .factory import _check_method, resolve_sampler, stack_transforms
from .pipe import EVENTS, PipeLTLEnv

__all__ = ["make_pipe_env", "pipe_task_sampler"]


def pipe_task_sampler(depth="2-4") -> GridTaskSampler:
    """The paper's task space with the gauge's reading as the uncertain disjunction (Section VI.C: "the
    proposition assigned to whether the meter value is normal or abnormal is set to the uncertain
    disjunction"): ``(F(normal & S_n) | F(abnormal & S_a)) | S_c`` over the 10 event propositions."""
    return GridTaskSampler(depth=depth, uncertain=("normal", "abnormal"), others=EVENTS)


def make_pipe_env(num_envs: int = 1, method: str = "ours", seed: int = 0, *, depth="2-4",
                  render: str = "live", num_workers: int = 0,
                  task_sampler: TaskSampler | str | None = None, detector: str = "expert_beginner",
                  p_expert: float = 0.5, p_high: float = 0.95, p_low: float = 0.5,
                  query_failure_prob: float = 0.1, bonus: float = 0.4, max_support: int = 8,
                  max_nodes: int = 64, max_steps: int = 200, new_map_each_episode: bool = False,
                  map_seed: int | None = None) -> TransformedEnv:
    """The pipe-inspection env with the full stack of ``method`` (defaults: the paper's setting).

    Args:
        num_envs: B, the batch of envs stepped together.
        method: one of :data:`~laqbl_rl.envs.factory.METHODS`.
        seed: seeds the base env (gauge readings) and each transform.
        depth: task depth range ("2-4" training, 5 out of distribution).
        render: ``"live"`` (render the scene at every step) or ``"cache"`` (the 48 distinct images rendered
            once, then looked up; exact): :class:`~laqbl_rl.envs.pipe.PipeLTLEnv`.
        num_workers: render processes (0: render in this process).
        task_sampler: a sampler, a sampler id (``"grid"`` = the default pipe task space, ``"Until_1_3_1_2"``,
            ...) or ``None`` for :func:`pipe_task_sampler`.
        detector, p_expert, p_high, p_low, query_failure_prob, bonus, max_support, max_nodes, max_steps:
            as :func:`~laqbl_rl.envs.factory.make_grid_env`.
        new_map_each_episode: only ``False``: the pipe layout is fixed (accepted for the grid's interface).
        map_seed: accepted for the grid's interface; the layout is fixed, so it changes nothing.
    """
    _check_method(method)
    if new_map_each_episode:
        raise ValueError("new_map_each_episode=True: the pipe env's layout is fixed (paper Section VI.C)")
    props = PipeLTLEnv.propositions
    sampler = resolve_sampler(task_sampler, pipe_task_sampler(depth), props, depth)
    base = PipeLTLEnv(num_envs=num_envs, seed=seed, max_steps=max_steps, render=render, num_workers=num_workers,
                      map_seed=map_seed)
    return stack_transforms(base, method, seed, propositions=props, uncertain_groups=PipeLTLEnv.uncertain_groups,
                            task_sampler=sampler, n_moves=4, noop_action=4, detector=detector, p_expert=p_expert,
                            p_high=p_high, p_low=p_low, query_failure_prob=query_failure_prob, bonus=bonus,
                            max_support=max_support, max_nodes=max_nodes)
