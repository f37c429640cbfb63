"""Two-loss PPO for LAQBL (paper Section IV: pi^a and pi^q, each with its own belief-LTL embedding,
trained by PPO on the shared env; Section V.B.2 and LTL2Action's hyperparameters).

One TorchRL ``Collector`` steps the full transform stack; every step writes both action keys. Each
actor has its own critic, GAE (:func:`~laqbl_rl.training.advantage.decision_point_gae`: an actor
learns only from its own steps, and rewards arriving on the other actor's steps are credited to its
preceding decision), ``ClipPPOLoss`` and Adam optimizer. :func:`train` is the whole loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn
from torchrl.collectors import Collector
from torchrl.objectives import ClipPPOLoss

from .. import keys
from ..graphs import FormulaVocabulary
from ..metrics import EpisodeMetrics
from ..models import make_laqbl_policies
from ..models.phase_policy import PhaseGatedPolicy
from .advantage import decision_point_gae
from .checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from .config import TrainConfig, to_dict
from .logging import make_logger, truncate_csv_logs

__all__ = ["AgentModels", "build_models", "make_env_for", "train"]


def make_env_for(cfg: TrainConfig, num_envs: int, seed: int, **overrides):
    """The env stack of ``cfg.method`` (training: ``seed`` = cfg.seed; evaluation: a test seed)."""
    e = cfg.env
    options = dict(depth=e.depth, detector=e.detector, p_expert=e.p_expert, p_high=e.p_high, p_low=e.p_low,
                   query_failure_prob=e.query_failure_prob, bonus=e.bonus, max_support=e.max_support,
                   max_nodes=e.max_nodes, max_steps=e.max_steps, new_map_each_episode=e.new_map_each_episode)
    options.update({k: v for k, v in overrides.items() if v is not None})
    if e.name == "grid":
        from ..envs import make_grid_env

        return make_grid_env(num_envs, cfg.method, seed, **options)
    from ..envs import make_pipe_env

    options.pop("new_map_each_episode", None)
    options.setdefault("render", e.render)
    options.setdefault("num_workers", e.num_workers)
    return make_pipe_env(num_envs, cfg.method, seed, **options)


class AgentModels(nn.Module):
    """The trained modules of one run (what a checkpoint's ``models`` entry holds).

    ``actors``: per action key (``action``, ``query``) its ProbabilisticActor, critic and own phase
    (0 move steps, 1 query steps, ``None`` every step).
    """

    def __init__(self, cfg: TrainConfig, propositions, state: str):
        super().__init__()
        vocab = FormulaVocabulary(propositions).size
        nets = make_laqbl_policies(vocab, n_moves=4, state=state, query_as_action=cfg.method == "query_action")
        self.action_actor, self.action_critic = nets.action_actor, nets.action_critic
        self.query_actor, self.query_critic = None, None
        if cfg.method in ("ours", "ltl2action"):
            self.query_actor, self.query_critic = nets.query_actor, nets.query_critic
            # each actor runs only on the rows of its phase (same keys as TensorDictSequential(pi^a, pi^q))
            self.policy = PhaseGatedPolicy({0: self.action_actor, 1: self.query_actor}, {0: 4, 1: 2})
            self.phases = {keys.ACTION: 0, keys.QUERY: 1}
        elif cfg.method == "regular_query":
            self.policy = self.action_actor
            self.phases = {keys.ACTION: 0}
        else:  # query_action: one actor on every step
            self.policy = self.action_actor
            self.phases = {keys.ACTION: None}

    def actor_critic(self, key: str):
        return (self.action_actor, self.action_critic) if key == keys.ACTION else (self.query_actor, self.query_critic)


def build_models(cfg: TrainConfig, env) -> AgentModels:
    base = env.base_env
    return AgentModels(cfg, base.propositions, "grid" if cfg.env.name == "grid" else "pipe")


@dataclass
class _Learner:
    """One actor's PPO machinery."""

    key: str
    phase: int | None
    critic: nn.Module
    loss: ClipPPOLoss
    optim: torch.optim.Optimizer


def _make_learners(cfg: TrainConfig, models: AgentModels) -> list[_Learner]:
    out = []
    for key, phase in models.phases.items():
        actor, critic = models.actor_critic(key)
        loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.loss.clip_epsilon, entropy_coeff=cfg.loss.entropy_coeff,
                           critic_coeff=cfg.loss.critic_coeff, loss_critic_type="l2",
                           clip_value=cfg.loss.clip_epsilon if cfg.loss.clip_value else None,
                           normalize_advantage=cfg.loss.normalize_advantage)
        loss.set_keys(action=key, sample_log_prob=f"{key}_log_prob", value=f"{key}_value",
                      advantage=f"{key}_advantage", value_target=f"{key}_value_target")
        params = list({id(p): p for p in loss.parameters()}.values())
        optim = torch.optim.Adam(params, lr=cfg.optim.lr, eps=cfg.optim.eps)
        out.append(_Learner(key, phase, critic, loss, optim))
    return out


@torch.no_grad()
def _advantages(batch, learner: _Learner, cfg: TrainConfig) -> torch.Tensor:
    """Writes ``<key>_advantage`` / ``_value_target`` / ``_value`` into ``batch`` [B,T]; returns the
    mask of this actor's usable decisions."""
    b, t = batch.shape
    flat = batch.reshape(-1)
    learner.critic(flat)
    value = flat.get(f"{learner.key}_value").reshape(b, t)
    batch.set(f"{learner.key}_value", value.unsqueeze(-1))
    last = batch[:, -1].get("next").clone(False)
    next_value = learner.critic(last).get(f"{learner.key}_value").reshape(b)
    if learner.phase is None:
        own = torch.ones(b, t, dtype=torch.bool)
        next_own = torch.ones(b, dtype=torch.bool)
    else:
        own = batch.get(keys.PHASE) == learner.phase
        next_own = last.get(keys.PHASE) == learner.phase
    adv, target, valid = decision_point_gae(
        batch.get(("next", keys.REWARD)).reshape(b, t), batch.get(("next", keys.DONE)).reshape(b, t), own, value,
        next_value, next_own, cfg.loss.gamma, cfg.loss.lmbda)
    batch.set(f"{learner.key}_advantage", adv.unsqueeze(-1))
    batch.set(f"{learner.key}_value_target", target.unsqueeze(-1))
    return own & valid


def _update(learner: _Learner, data, cfg: TrainConfig) -> dict[str, float]:
    """PPO epochs over this actor's own decisions; returns the mean of the loss terms."""
    n = data.shape[0]
    sums: dict[str, float] = {}
    count = 0
    for _ in range(cfg.loss.epochs):
        for idx in torch.randperm(n).split(cfg.loss.minibatch_size):
            out = learner.loss(data[idx])
            loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            learner.optim.zero_grad()
            loss.backward()
            grad = torch.nn.utils.clip_grad_norm_(learner.optim.param_groups[0]["params"], cfg.optim.max_grad_norm)
            learner.optim.step()
            for k in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "clip_fraction", "kl_approx"):
                if k in out.keys():
                    sums[k] = sums.get(k, 0.0) + float(out[k].detach().mean())
            sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad)
            count += 1
    return {k: v / max(count, 1) for k, v in sums.items()}


def train(cfg: TrainConfig) -> dict:
    """Train ``cfg.method`` and return the last logged metrics. Resumes when ``cfg.resume``."""
    torch.set_num_threads(cfg.threads)
    run_dir = Path(cfg.logger.log_dir) / cfg.run_name
    ckpt_path = run_dir / "checkpoint.pt"
    frames, updates = 0, 0
    state = None
    if cfg.resume and ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        frames, updates = state["frames"], state["updates"]
    torch.manual_seed(cfg.seed)
    # a resumed run starts fresh episodes from a seed of its own (the map stays: map_seed = cfg.seed)
    env = make_env_for(cfg, cfg.env.num_envs, cfg.seed + 1_000_003 * updates, map_seed=cfg.seed)
    models = build_models(cfg, env)
    learners = _make_learners(cfg, models)
    if state is not None:
        models.load_state_dict(state["models"])
        for ln in learners:
            ln.optim.load_state_dict(state["optimizers"][ln.key])
        set_rng_state(state["rng"])
    if state is not None and cfg.logger.backend == "csv":
        truncate_csv_logs(run_dir, frames)
    logger = make_logger(cfg, run_dir)
    _write_config(cfg, run_dir)
    print(f"[laqbl_rl] run {cfg.run_name}: logs in {run_dir} ({cfg.logger.backend}), checkpoint {ckpt_path}"
          + (f", resumed at {frames} frames" if state is not None else ""), flush=True)

    remaining = cfg.collector.total_frames - frames
    metrics_out: dict = {"frames": frames}
    if remaining <= 0:
        return metrics_out
    collector = Collector(env, models.policy, frames_per_batch=cfg.collector.frames_per_batch,
                          total_frames=math.ceil(remaining / cfg.collector.frames_per_batch)
                          * cfg.collector.frames_per_batch, auto_register_policy_transforms=False)
    bar = _progress(cfg, frames)
    t_last = time.perf_counter()

    def checkpoint():
        save_checkpoint(ckpt_path, {"models": models.state_dict(), "frames": frames, "updates": updates,
                                    "optimizers": {ln.key: ln.optim.state_dict() for ln in learners},
                                    "rng": rng_state(), "config": to_dict(cfg)})

    try:
        for batch in collector:
            # -- the training step: advantages per actor, then PPO on each actor's own decisions ------
            batch = batch.reshape(cfg.env.num_envs, -1) if batch.ndim == 1 else batch
            episodes = EpisodeMetrics(batch.shape[0])
            episodes.update_batch(batch)
            masks = {ln.key: _advantages(batch, ln, cfg) for ln in learners}
            losses = {ln.key: _update(ln, batch[masks[ln.key]], cfg) for ln in learners}
            collector.update_policy_weights_()
            frames += batch.numel()
            updates += 1
            # -- logging and checkpoints -------------------------------------------------------------
            now = time.perf_counter()
            fps = batch.numel() / (now - t_last)
            t_last = now
            metrics_out = _log(logger, frames, episodes.summary(), losses, fps, batch, cfg)
            if bar is not None:
                bar.update(batch.numel())
                bar.set_postfix(ret=f"{metrics_out.get('return_mean', float('nan')):.3f}", fps=f"{fps:.0f}")
            if updates % cfg.logger.checkpoint_interval == 0:
                checkpoint()
        checkpoint()
    finally:
        collector.shutdown()
        if bar is not None:
            bar.close()
    return metrics_out


def _write_config(cfg: TrainConfig, run_dir: Path) -> None:
    """Every hyperparameter of the run, next to its logs (``config.json``)."""
    import json

    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(to_dict(cfg), indent=2))


def _progress(cfg: TrainConfig, frames: int):
    if not cfg.logger.progress_bar:
        return None
    from tqdm import tqdm

    return tqdm(total=cfg.collector.total_frames, initial=frames, unit="frames", dynamic_ncols=True)


def _log(logger, frames: int, episodes: dict, losses: dict, fps: float, batch, cfg: TrainConfig) -> dict:
    out: dict[str, float] = {"frames": frames, "fps": fps}
    for k, v in episodes.items():
        if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v)):
            out[f"train/{k}" if k != "return_mean" else "return_mean"] = float(v)
    phase = batch.get(keys.PHASE, None)
    if phase is not None and keys.QUERY in batch.keys():
        on_query = phase == 1
        queries = batch.get(keys.QUERY)[on_query]
        out["train/query_rate"] = float((queries == 1).float().mean()) if on_query.any() else 0.0
    for key, terms in losses.items():
        for k, v in terms.items():
            out[f"{key}/{k}"] = v
    if logger is not None and (frames // batch.numel()) % cfg.logger.log_interval == 0:
        for k, v in out.items():
            if k != "frames":
                logger.log_scalar(k, v, step=frames)
    return out
