"""What a run is built from, in one place for the trainer and for checkpoint loading (no import circle
between them): the env stack of a config (:func:`make_env_for`) and the trained modules
(:class:`AgentModels`, :func:`build_models`)."""

from __future__ import annotations

from dataclasses import fields

from torch import nn

from ..env_options import EnvOptions, PipeOptions
from ..envs.cells import NUM_MOVES
from ..graphs import FormulaVocabulary
from ..methods import method_spec
from ..models import make_laqbl_policies
from ..models.phase_policy import PhaseGatedPolicy
from .config import TrainConfig

__all__ = ["AgentModels", "build_models", "make_env_for"]


def make_env_for(cfg: TrainConfig, num_envs: int, seed: int, *, frames_done: int = 0, **overrides):
    """The env stack of ``cfg.method`` (training: ``seed`` = cfg.seed; evaluation: a test seed).
    ``frames_done``: the run's frames so far, where the bonus schedule (``env.bonus_start``) resumes."""
    e = cfg.env
    # the env group's settings of the factory (EnvOptions; PipeOptions adds the pipe's rendering)
    names = [f.name for f in fields(EnvOptions if e.name == "grid" else PipeOptions)]
    options = {k: getattr(e, k) for k in names}
    options.update({k: v for k, v in overrides.items() if v is not None})
    if e.name == "grid":
        from ..envs import make_grid_env

        return make_grid_env(num_envs, cfg.method, seed, frames_done=frames_done, **options)
    from ..envs import make_pipe_env

    return make_pipe_env(num_envs, cfg.method, seed, frames_done=frames_done, **options)


class AgentModels(nn.Module):
    """The trained modules of one run (what a checkpoint's ``models`` entry holds).

    ``policies``: per action key (``action``, ``query``) its ``ActorValueOperator`` (trunk, actor head,
    critic head: :func:`~laqbl_rl.models.make_actor_critic`); ``phases``: per action key the phase on
    which that actor decides (``MOVE_PHASE`` move steps, ``QUERY_PHASE`` query steps, ``None`` every step);
    ``policy``: what the collector runs. The actors are the method's (:meth:`~laqbl_rl.methods.MethodSpec.actors`).
    """

    def __init__(self, cfg: TrainConfig, propositions, state: str):
        super().__init__()
        vocab = FormulaVocabulary(propositions).size
        spec = method_spec(cfg.method)
        actors = spec.actors(NUM_MOVES)  # {action key: (phase, number of actions)}
        nets = make_laqbl_policies(vocab, n_moves=NUM_MOVES, state=state, method=spec,
                                   belief_confidence=cfg.model.belief_confidence,
                                   top_branch_feature=cfg.model.top_branch_feature,
                                   support_feature=cfg.model.support_feature,
                                   uncertain_head=cfg.model.uncertain_head,
                                   privileged_critic=cfg.model.privileged_critic)
        self.policies = nn.ModuleDict(nets.operators)
        self.phases = {key: phase for key, (phase, _n) in actors.items()}
        if len(actors) > 1:
            # each actor runs only on the rows of its phase (same keys as TensorDictSequential(pi^a, pi^q))
            self.policy = PhaseGatedPolicy({phase: nets.actors[key] for key, (phase, _n) in actors.items()},
                                           {phase: n for phase, n in actors.values()})
        else:  # one actor: on its phase's steps (regular_query) or on every step (query_action)
            self.policy = nets.action_actor


def build_models(cfg: TrainConfig, env) -> AgentModels:
    base = env.base_env
    return AgentModels(cfg, base.propositions, "grid" if cfg.env.name == "grid" else "pipe")
