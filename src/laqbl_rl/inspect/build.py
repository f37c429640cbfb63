"""The inspection's env and policy: the pipe scene with a method's stack, the operator in the detector's place
(:class:`~laqbl_rl.transforms.human_detector.HumanDetector` -> the method's query transform ->
``BeliefProgression``), and a checkpoint's learned action and query policies.

:func:`make_inspection_env` is :func:`~laqbl_rl.envs.factory.stack_transforms` with the human detector (same
transforms, same seeds); :func:`load_inspection` rebuilds a pipe checkpoint's stack and policies as
:func:`~laqbl_rl.training.checkpoint.load_policy_for_eval` does (its training settings; one env, B = 1).
"""

from __future__ import annotations

from torchrl.envs import Compose, TransformedEnv

from ..env_options import PipeOptions, env_options
from ..envs.cells import NUM_MOVES, STAY
from ..envs.factory import resolve_sampler
from ..envs.pipe import PipeLTLEnv
from ..envs.pipe_factory import pipe_task_sampler
from ..methods import method_spec
from ..training.build import build_models
from ..training.checkpoint import EVAL_SETTINGS, load_checkpoint, load_models, sampling_policy
from ..training.config import from_dict
from ..transforms import BeliefProgression
from ..transforms.human_detector import HumanDetector

__all__ = ["load_inspection", "make_inspection_env"]


def make_inspection_env(method: str = "ours", seed: int = 0, *, operator=None, **options) -> TransformedEnv:
    """One pipe env (B = 1) with ``method``'s stack and a :class:`HumanDetector` asking ``operator``.

    ``options``: the fields of :class:`~laqbl_rl.env_options.PipeOptions` (default ``render="cache"``: the
    48 distinct images rendered once, exact; ``num_workers`` must stay 0: the session steps the env in a
    thread of the server's process); ``task_sampler`` may be a sampler (tests pass a fixed task)."""
    spec = method_spec(method)
    options = {"render": "cache", **options}
    opts = env_options(PipeOptions, options, "make_inspection_env")
    if opts.num_workers:
        raise ValueError("make_inspection_env: num_workers must be 0 (the session renders in its own thread)")
    props = PipeLTLEnv.propositions
    sampler = resolve_sampler(opts.task_sampler, pipe_task_sampler(opts.depth), props, opts.depth)
    base = PipeLTLEnv(num_envs=1, seed=seed, max_steps=opts.max_steps, render=opts.render, num_workers=0)
    detector = HumanDetector(base.propositions, base.uncertain_groups, operator=operator, seed=seed * 7919 + 1)
    query_t = spec.query_transform(NUM_MOVES, STAY, opts.query_failure_prob, seed=seed * 7919 + 2)
    belief_t = BeliefProgression(base.propositions, sampler, bonus=opts.bonus, max_support=opts.max_support,
                                 max_nodes=opts.max_nodes, most_likely=spec.most_likely, seed=seed * 7919 + 3)
    return TransformedEnv(base, Compose(detector, query_t, belief_t))


def load_inspection(path, seed: int = 10_000, *, operator=None, **overrides):
    """``(env, policy, info)`` for a pipe checkpoint: its stack (its training settings, but ``overrides``,
    e.g. ``max_steps`` or ``render``) with the human detector, and its learned policies (sampling, as
    ``laqbl_rl.evaluate``). Raises :class:`~laqbl_rl.training.checkpoint.CheckpointError` for a file that
    is not a checkpoint and ``ValueError`` for one that is not the pipe scene's."""
    state = load_checkpoint(path)
    cfg = from_dict(state["config"])
    if cfg.env.name != "pipe":
        raise ValueError(f"checkpoint {path} was trained on env {cfg.env.name!r}; the inspection page is for the pipe "
                         "scene: pass a pipe checkpoint (make train-pipe writes runs/pipe_<method>_seed<seed>/"
                         "checkpoint.pt)")
    settings = {k: getattr(cfg.env, k) for k in EVAL_SETTINGS if k != "detector" and not k.startswith("p_")}
    settings.update({k: v for k, v in overrides.items() if v is not None})
    env = make_inspection_env(cfg.method, seed, operator=operator, **settings)
    models = build_models(cfg, env)
    load_models(models, state, path)
    models.eval()
    return env, sampling_policy(models.policy), {"method": cfg.method, "frames": state["frames"], "settings": settings}
