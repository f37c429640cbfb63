"""Two-loss PPO for LAQBL (paper Section IV: pi^a and pi^q, each with its own belief-LTL embedding,
trained by PPO on the shared env; Section V.B.2 and LTL2Action's hyperparameters).

One TorchRL ``Collector`` steps the full transform stack; every step writes both action keys. Each
actor has its own critic, GAE (:func:`~laqbl_rl.training.advantage.decision_point_gae`: an actor
learns only from its own steps, and rewards arriving on the other actor's steps are credited to its
preceding decision), ``ClipPPOLoss`` and Adam optimizer. :func:`train` is the whole loop. The update runs
on ``cfg.device`` (:func:`learner_models`; the collector's policy stays on the CPU and gets the weights after
each update).
"""

from __future__ import annotations

import copy
import functools
import math
import time
from dataclasses import dataclass

import torch
from torch import nn
from torchrl.collectors import Collector
from torchrl.objectives import ClipPPOLoss, KLPENPPOLoss
from torchrl.weight_update import SharedMemWeightSyncScheme

from .. import keys
from ..belief import annealed_bonus
from ..methods import MOVE_PHASE, QUERY_PHASE
from ..metrics import EpisodeMetrics
from ..models import ConfidenceGatedHead, value_operator
from ..transforms import EXPERT, belief_transform_of
from .advantage import decision_point_gae
from .bonus_gate import BonusGate
from .build import AgentModels, build_models, make_env_for
from .checkpoint import (
    load_models,
    rng_state,
    save_checkpoint,
    set_rng_state,
    widen_head_inputs,
)
from .config import TrainConfig, check_device, to_dict
from .guide_imitation import guide_imitation_loss
from .guided import GUIDED, GuidedSwitch, leave_schedule
from .lr_schedule import lr_factor, set_lr_factor
from .run_dir import open_run
from .task_priority import TaskPriority

__all__ = ["AgentModels", "apply_lr_schedule", "build_models", "copy_weights_", "decision_weights", "learner_models",
           "make_env_for", "ppo_step", "run_lr_factor", "set_bonus_clock", "train", "update_actor"]


def make_collector(cfg: TrainConfig, env, policy, total_frames: int, seed: int, frames_done: int = 0):
    """The run's TorchRL collector.

    ``collector.async_collection=true`` (default): one worker process steps its own copy of the env stack
    (built there from ``cfg``) while this process runs the PPO update, so collection and the update use
    both cores. Weights travel by ``SharedMemWeightSyncScheme(atomic=True)``: the worker keeps a private
    copy, so the optimizer's in-place steps never reach it mid-update; ``update_policy_weights_()`` after
    each update stages the new weights and the worker swaps them in between two policy calls. A batch is
    therefore collected by the weights of the update before the previous one and of the previous one
    (measured step by step: tests/test_training.py), at most one update behind, and every step by one
    complete version. PPO's ratio uses the log-probs logged with each action, so it stays the ratio to
    the behaviour policy. ``false``: collection and update alternate in this process.
    """
    fpb = cfg.collector.frames_per_batch
    if not cfg.collector.async_collection:
        return Collector(env, policy, frames_per_batch=fpb, total_frames=total_frames,
                         auto_register_policy_transforms=False)
    env.close()  # the worker builds its own
    make = functools.partial(make_env_for, cfg, cfg.env.num_envs, seed, map_seed=cfg.training_map_seed,
                             frames_done=frames_done)
    return Collector([make], policy, num_collectors=1, sync=False, frames_per_batch=fpb,
                     total_frames=total_frames, auto_register_policy_transforms=False,
                     weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
                     num_threads=cfg.threads, num_sub_threads=cfg.threads)


@dataclass
class _Learner:
    """One actor's PPO machinery: its trunk (written once per minibatch), the loss on its two heads, the
    value operator (trunk + critic head) for the advantages, and its optimizer (trunk and heads)."""

    key: str
    phase: int | None
    trunk: nn.Module
    value: nn.Module
    loss: ClipPPOLoss
    optim: torch.optim.Optimizer
    base_lrs: tuple[float, ...]  #: each parameter group's lr from the config, which optim.lr_schedule scales
    head: nn.Module  #: the actor head (a ProbabilisticActor on the trunk's features): its distribution


class AdvantageRequired:
    """Stands in for ``ClipPPOLoss``'s value estimator, which the loss runs (a plain per-step GAE, wrong for
    two actors taking turns) when a minibatch lacks ``<key>_advantage``: here that is an error."""

    def __init__(self, key: str):
        self.key = key

    def __call__(self, *args, **kwargs):
        raise RuntimeError(f"the minibatch has no {self.key}_advantage: compute the decision-point advantages "
                           "(trainer._advantages) before the PPO loss; ClipPPOLoss's own GAE is not used here")


def actor_loss_settings(cfg: TrainConfig, key: str) -> tuple[float, bool]:
    """``(entropy_coeff, normalize_advantage)`` of the actor on action key ``key``: ``loss.entropy_coeff`` and
    ``loss.normalize_advantage``, except where ``loss.query_entropy_coeff`` / ``loss.query_normalize_advantage``
    set the query actor's own."""
    entropy, normalize = cfg.loss.entropy_coeff, cfg.loss.normalize_advantage
    if key == keys.QUERY:
        if cfg.loss.query_entropy_coeff is not None:
            entropy = cfg.loss.query_entropy_coeff
        if cfg.loss.query_normalize_advantage is not None:
            normalize = cfg.loss.query_normalize_advantage
    return entropy, normalize


def _make_learners(cfg: TrainConfig, models: AgentModels) -> list[_Learner]:
    out = []
    for key, phase in models.phases.items():
        policy = models.policies[key]
        entropy_coeff, normalize = actor_loss_settings(cfg, key)
        common = dict(entropy_coeff=entropy_coeff, critic_coeff=cfg.loss.critic_coeff, loss_critic_type="l2",
                      clip_value=cfg.loss.clip_epsilon if cfg.loss.clip_value else None, normalize_advantage=normalize,
                      # per-decision terms when update_actor weights them (loss.uncertainty_weight)
                      reduction="none" if cfg.loss.uncertainty_weight > 0 else "mean")
        if cfg.loss.policy_loss == "kl":  # the old policy's logits, logged by the collector, give KL(old || new)
            loss = KLPENPPOLoss(policy.get_policy_head(), policy.get_value_head(), dtarg=cfg.loss.kl_target,
                                beta=cfg.loss.kl_beta, **common)
        else:
            loss = ClipPPOLoss(policy.get_policy_head(), policy.get_value_head(), clip_epsilon=cfg.loss.clip_epsilon,
                               **common)
        loss.set_keys(action=key, sample_log_prob=f"{key}_log_prob", value=f"{key}_value",
                      advantage=f"{key}_advantage", value_target=f"{key}_value_target")
        loss.value_estimator = AdvantageRequired(key)  # never ClipPPOLoss's own GAE
        params = list({id(p): p for p in (*policy.parameters(), *loss.parameters())}.values())
        # fused: one kernel for all parameters (CPU and CUDA), the same maths as the default loop
        lr = cfg.optim.query_lr if key == keys.QUERY and cfg.optim.query_lr is not None else cfg.optim.lr
        groups = _param_groups(params, policy, lr, cfg.optim.uncertain_head_lr)
        if cfg.optim.name == "sgd":
            optim = torch.optim.SGD(groups, lr=lr, momentum=cfg.optim.momentum)
        else:
            optim = torch.optim.Adam(groups, lr=lr, eps=cfg.optim.eps, fused=True)
        out.append(_Learner(key, phase, policy.module[0], value_operator(policy), loss, optim,
                            tuple(g["lr"] for g in optim.param_groups), policy.get_policy_head()))
    return out


def _param_groups(params: list, policy: nn.Module, lr: float, uncertain_lr: float | None) -> list[dict]:
    """One parameter group at ``lr``; with ``optim.uncertain_head_lr``, the second heads of
    ``model.uncertain_head`` (:class:`~laqbl_rl.models.ConfidenceGatedHead` ``.uncertain``) in a group of their own."""
    if uncertain_lr is None:
        return [{"params": params}]
    apart = {id(p) for m in policy.modules() if isinstance(m, ConfidenceGatedHead) for p in m.uncertain.parameters()}
    return [{"params": [p for p in params if id(p) not in apart]},
            {"params": [p for p in params if id(p) in apart], "lr": uncertain_lr}]


@torch.no_grad()
def _advantages(batch, ln: _Learner, cfg: TrainConfig) -> torch.Tensor:
    """Decision-point GAE for one actor: writes ``<key>_value`` / ``_advantage`` / ``_value_target`` into
    ``batch`` [B,T] and returns the mask of this actor's usable decisions.

    The critic runs on this actor's own steps only (``decision_point_gae`` reads V on own steps alone;
    ``<key>_value`` is 0 elsewhere), and on the trunk's input keys only. The moves of a guided switch
    (``guided``, :mod:`~laqbl_rl.training.guided`) are not the action actor's own: env transitions to it."""
    b, t = batch.shape
    own, next_own = _own_steps(batch, ln)
    if ln.phase == MOVE_PHASE and GUIDED in batch.keys():
        own = own & ~batch.get(GUIDED).reshape(b, t)
    value, adv, target, valid = _decision_gae(batch, ln, cfg, own, next_own)
    batch.set(f"{ln.key}_value", value.unsqueeze(-1))
    batch.set(f"{ln.key}_advantage", adv.unsqueeze(-1))
    batch.set(f"{ln.key}_value_target", target.unsqueeze(-1))
    return own & valid


@torch.no_grad()
def _guide_advantages(batch, ln: _Learner, cfg: TrainConfig) -> torch.Tensor:
    """For ``loss.guide_imitation_coeff`` (:mod:`~laqbl_rl.training.guide_imitation`): decision-point GAE of the
    action actor with the guided moves counted as its decisions; writes ``<key>_guide_advantage`` into ``batch``
    [B,T] and returns the mask of the guided moves whose advantage is complete. Nothing else is written: the
    PPO term's entries are :func:`_advantages`'."""
    b, t = batch.shape
    own, next_own = _own_steps(batch, ln)
    guided = batch.get(GUIDED).reshape(b, t)
    _, adv, _, valid = _decision_gae(batch, ln, cfg, own, next_own)
    batch.set(f"{ln.key}_guide_advantage", adv.unsqueeze(-1))
    return own & guided & valid


def _own_steps(batch, ln: _Learner) -> tuple[torch.Tensor, torch.Tensor]:
    """``(own [B,T], next_own [B])``: the steps of this actor's phase (every step for a single actor), and
    whether the batch's last next-state is one."""
    b, t = batch.shape
    dev = batch.device
    if ln.phase is None:
        return torch.ones(b, t, dtype=torch.bool, device=dev), torch.ones(b, dtype=torch.bool, device=dev)
    return batch.get(keys.PHASE) == ln.phase, batch[:, -1].get("next").get(keys.PHASE) == ln.phase


def _decision_gae(batch, ln: _Learner, cfg: TrainConfig, own: torch.Tensor, next_own: torch.Tensor):
    """``(value, advantage, value_target, valid)`` [B,T] of :func:`decision_point_gae` with ``own`` as the
    actor's decisions; the critic runs on those steps (and the last next-state where ``next_own``) only."""
    b, t = batch.shape
    dev = batch.device
    value_key = f"{ln.key}_value"
    rows = own.reshape(-1).nonzero().squeeze(-1)
    value = torch.zeros(b * t, device=dev)
    if rows.numel():
        value[rows] = ln.value(batch.select(*ln.trunk.in_keys).reshape(-1)[rows]).get(value_key).reshape(-1)
    value = value.reshape(b, t)
    last = batch[:, -1].get("next").select(*ln.trunk.in_keys)
    next_value = torch.zeros(b, device=dev)
    if next_own.any():
        next_value[next_own] = ln.value(last[next_own]).get(value_key).reshape(-1)
    adv, target, valid = decision_point_gae(
        batch.get(("next", keys.REWARD)).reshape(b, t), batch.get(("next", keys.DONE)).reshape(b, t), own, value,
        next_value, next_own, cfg.loss.gamma, cfg.loss.lmbda, cfg.loss.discount)
    return value, adv, target, valid


def _minibatch_keys(ln: _Learner) -> list:
    """What one PPO minibatch of ``ln`` reads: the trunk's inputs, the loss's (its features are written by
    the trunk) and the three entries of :func:`_advantages`. Indexing only these (not the collector's
    ~60 entries, ``next`` included) is most of the cost of cutting minibatches."""
    feats = list(ln.trunk.out_keys)
    wanted = [*ln.trunk.in_keys, *(k for k in ln.loss.in_keys if k not in feats and
                                   not (isinstance(k, tuple) and k[-1] in feats)),
              f"{ln.key}_value", f"{ln.key}_advantage", f"{ln.key}_value_target"]
    return list(dict.fromkeys(wanted))


_TERMS = ("loss_objective", "loss_critic", "loss_entropy", "entropy", "clip_fraction", "kl_approx")
_LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")


def ppo_step(batch, learners: list[_Learner], cfg: TrainConfig) -> dict[str, dict[str, float]]:
    """One update on a collected batch ``[B, T]``: for each actor, advantages on its own decisions, then
    ``loss.epochs`` passes of minibatches (:func:`update_actor`). Returns the mean of the loss terms per actor."""
    out = {}
    for ln in learners:
        mask = _advantages(batch, ln, cfg)
        data = batch.select(*_minibatch_keys(ln))[mask]  # this actor's own, complete decisions
        adv = data.get(f"{ln.key}_advantage")  # its scale against the entropy bonus: README, "Training"
        stats = {"advantage_std": float(adv.std()) if adv.numel() > 1 else 0.0,
                 "advantage_abs_mean": float(adv.abs().mean()) if adv.numel() else 0.0}
        guide = None  # loss.guide_imitation_coeff: the guided moves, with their advantages (guide_imitation.py)
        if cfg.loss.guide_imitation_coeff > 0 and ln.phase == MOVE_PHASE and GUIDED in batch.keys():
            gmask = _guide_advantages(batch, ln, cfg)
            guide = batch.select(*ln.trunk.in_keys, ln.key, f"{ln.key}_guide_advantage")[gmask]
            gadv = guide.get(f"{ln.key}_guide_advantage")
            stats.update(guide_moves=float(gadv.numel()),
                         guide_positive_share=float((gadv > 0).float().mean()) if gadv.numel() else 0.0)
        scale = stats["advantage_std"] if cfg.loss.normalize_advantage and stats["advantage_std"] > 0 else 1.0
        out[ln.key] = {**update_actor(ln, data, cfg, guide, scale), **stats}
    return out


def decision_weights(mb, c: float) -> torch.Tensor | None:
    """``loss.uncertainty_weight``: per decision ``1 + c H(b)``, H the entropy (nats) of the belief weights
    ``belief_weights`` [N, K] (empty slots are 0 and add nothing), normalised to mean 1 over the minibatch;
    ``None`` for ``c == 0`` (unweighted)."""
    if c <= 0:
        return None
    b = mb.get(keys.BELIEF_WEIGHTS).float()
    w = 1.0 + c * (-torch.special.xlogy(b, b).sum(-1)).clamp(min=0.0)
    return (w / w.mean()).reshape(-1).detach()


def _weighted_mean(term: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    if weights is None or term.numel() == 1:
        return term.mean()
    return (term.reshape(-1) * weights).mean()


def update_actor(ln: _Learner, data, cfg: TrainConfig, guide=None, scale: float = 1.0) -> dict[str, float]:
    """PPO on one actor's decisions ``data`` [N] (with ``<key>_advantage`` / ``_value`` / ``_value_target``):
    ``loss.epochs`` passes of shuffled minibatches: trunk -> PPO loss on the heads -> backward -> clip ->
    Adam step. Returns the mean of the loss terms and of the gradient norm.

    ``guide`` [G] (``loss.guide_imitation_coeff``): guided moves with ``<key>_guide_advantage``; each epoch
    shuffles them into as many slices as there are minibatches, and each minibatch's loss gains
    ``guide_imitation_coeff * guide_imitation_loss`` on its slice (advantages divided by ``scale``)."""
    sums, count = dict.fromkeys(_TERMS + ("grad_norm",) + (() if guide is None else ("loss_guide_imitation",)), 0.0), 0
    for _ in range(cfg.loss.epochs):
        order = torch.randperm(data.shape[0], device=data.device).split(cfg.loss.minibatch_size)
        slices = (None,) * len(order) if guide is None else \
            torch.randperm(guide.shape[0], device=guide.device).tensor_split(len(order))
        for idx, gidx in zip(order, slices, strict=True):
            mb = ln.trunk(data[idx])  # <key>_features, once for both heads
            terms = ln.loss(mb)
            weights = decision_weights(mb, cfg.loss.uncertainty_weight)
            # ClipPPOLoss leaves out a term whose coefficient is 0 (loss.critic_coeff=0: the critic stays fixed)
            loss = sum(_weighted_mean(terms[k], weights) for k in _LOSS_TERMS if k in terms.keys())
            if gidx is not None and gidx.numel():
                gmb = ln.trunk(guide[gidx])
                imit = guide_imitation_loss(ln.head.get_dist(gmb).log_prob(gmb.get(ln.key)),
                                            gmb.get(f"{ln.key}_guide_advantage"), scale)
                loss = loss + cfg.loss.guide_imitation_coeff * imit
                sums["loss_guide_imitation"] += float(imit.detach())
            ln.optim.zero_grad()
            loss.backward()
            grad = torch.nn.utils.clip_grad_norm_([p for g in ln.optim.param_groups for p in g["params"]],
                                                  cfg.optim.max_grad_norm)
            ln.optim.step()
            for k in _TERMS:
                if k in terms.keys():
                    sums[k] += float(terms[k].detach().mean())
            sums["grad_norm"] += float(grad)
            count += 1
    return {k: v / max(count, 1) for k, v in sums.items()}


def train(cfg: TrainConfig) -> dict:
    """Train ``cfg.method`` and return the last logged metrics. Resumes when ``cfg.resume``."""
    torch.set_num_threads(cfg.threads)
    device = check_device(cfg.device)  # before the run folder is touched: a missing GPU changes nothing there
    # the run folder: refuses to mix two runs or to resume with another config, loads the checkpoint
    # when resuming (or branch_from's or init_from's for a new run), removes killed saves' temp files, opens the logger,
    # writes config.json (run_dir.py)
    frames, updates, state, run_dir, ckpt_path, logger, warm, state_from = open_run(cfg)
    torch.manual_seed(cfg.seed)
    gate = _bonus_gate(cfg, state)  # None: r~'s schedule runs on the frame count
    # a resumed run starts fresh episodes from a seed of its own (the map stays: cfg.training_map_seed)
    env = make_env_for(cfg, cfg.env.num_envs, cfg.seed + 1_000_003 * updates, map_seed=cfg.training_map_seed,
                       frames_done=frames if gate is None else gate.clock)
    priority = _task_priority(cfg, state, env)  # None: tasks drawn uniformly
    models = build_models(cfg, env)  # the collector's policy, on the CPU; checkpoints are written from it
    if warm is not None:  # a checkpoint without model.privileged_critic or model.belief_confidence may start a
        # run with it: its heads gain zero weights on the new features (widen_head_inputs)
        saved = widen_head_inputs(models, warm["models"])
        load_models(models, {**warm, "models": saved}, cfg.init_from)
        print(f"[laqbl_rl] run {cfg.run_name}: weights from {cfg.init_from} ({warm.get('frames', 0)} frames)",
              flush=True)
    if state is not None:  # the run's own checkpoint, or (a new run) branch_from's
        load_models(models, state, state_from)
    trained = learner_models(models, device)  # what the update trains, on cfg.device
    learners = _make_learners(cfg, trained)
    if state is not None:
        for ln in learners:
            # the checkpoint gives the moments, this config the hyperparameters (a branch may change optim.lr)
            settings = [{k: v for k, v in g.items() if k != "params"} for g in ln.optim.param_groups]
            ln.optim.load_state_dict(state["optimizers"][ln.key])  # Adam moves its state to its parameters' device
            for group, own in zip(ln.optim.param_groups, settings, strict=True):
                group.update(own)
        set_rng_state(state["rng"])
    print(f"[laqbl_rl] run {cfg.run_name}: logs in {run_dir} ({cfg.logger.backend}), checkpoint {ckpt_path}"
          + ("" if state is None else f", resumed at {frames} frames" if state_from == ckpt_path
             else f", branched from {state_from} at {frames} frames"), flush=True)

    remaining = cfg.collector.total_frames - frames
    metrics_out: dict = {"frames": frames}
    if remaining <= 0:
        return metrics_out
    total = math.ceil(remaining / cfg.collector.frames_per_batch) * cfg.collector.frames_per_batch
    behaviour = models.policy  # what the collector acts with: the policies, or them with guided switches
    if cfg.collector.guided_switch_prob > 0 or cfg.collector.guided_approach_prob > 0:
        behaviour = GuidedSwitch(env, models.policy, cfg.collector.guided_switch_prob,
                                 cfg.collector.guided_switch_max_moves, seed=cfg.seed + 1_000_003 * updates,
                                 leave_max=guided_leave_max(cfg, frames),
                                 approach_prob=cfg.collector.guided_approach_prob,
                                 approach_leave_max=guided_approach_leave_max(cfg, frames),
                                 route=cfg.collector.guided_switch_route, after=cfg.collector.guided_switch_after,
                                 leave_from=cfg.collector.guided_switch_leave_from)
        stop_guides_if_due(behaviour, cfg, frames)
    if priority is not None:
        apply_task_priority(env, priority, cfg, frames)
    collector = make_collector(cfg, env, behaviour, total, seed=cfg.seed + 1_000_003 * updates,
                               frames_done=frames)
    bar = _progress(cfg, frames)
    t_last = time.perf_counter()

    def checkpoint():
        save_checkpoint(ckpt_path, {"models": models.state_dict(), "frames": frames, "updates": updates,
                                    "optimizers": {ln.key: ln.optim.state_dict() for ln in learners},
                                    "rng": rng_state(), "config": to_dict(cfg),
                                    **({} if gate is None else {"bonus_gate": gate.state_dict()}),
                                    **({} if priority is None else {"task_priority": priority.state_dict()})})

    try:
        for batch in collector:
            # -- the training step: advantages per actor, then PPO on each actor's own decisions ------
            batch = batch.reshape(cfg.env.num_envs, -1) if batch.ndim == 1 else batch
            episodes = EpisodeMetrics(batch.shape[0])
            episodes.update_batch(batch)
            apply_lr_schedule(learners, cfg, frames)  # g(frames done before this update)
            losses = ppo_step(batch.to(device), learners, cfg)
            if trained is not models:  # the update ran on cfg.device: the collector's copy gets its weights
                copy_weights_(models, trained)
            collector.update_policy_weights_()
            bonus_frames = None if gate is None else gate.clock  # the gated clock at this batch's resets
            if gate is not None:  # r~'s clock runs only while through is read (training.bonus_gate)
                gate.update(*episodes.through_counts(EXPERT), batch.numel())
                set_bonus_clock(env, gate.clock)
            frames += batch.numel()
            updates += 1
            if priority is not None:  # the counts of this batch's episodes; the weights for the next resets
                priority.update(batch)
                apply_task_priority(env, priority, cfg, frames)
            if isinstance(behaviour, GuidedSwitch):  # backward: L (and the approaches' L_a) grow
                behaviour.leave_max = guided_leave_max(cfg, frames)
                behaviour.approach_leave_max = guided_approach_leave_max(cfg, frames)
                stop_guides_if_due(behaviour, cfg, frames)
            # -- logging and checkpoints -------------------------------------------------------------
            now = time.perf_counter()
            fps = batch.numel() / (now - t_last)
            t_last = now
            metrics_out = _log(logger, frames, episodes.summary(), losses, fps, batch, cfg, bonus_frames, gate,
                               priority)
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


def run_lr_factor(cfg: TrainConfig, frames: int) -> float:
    """``optim.lr_schedule``'s factor on every lr after ``frames`` frames (training.lr_schedule)."""
    o = cfg.optim  # lr_factor is 1 for constant (whose lr_anneal_frames may be null) before it reads the rest
    return lr_factor(frames, o.lr_schedule, o.lr_anneal_start, o.lr_anneal_frames, o.lr_final_factor)


def apply_lr_schedule(learners: list[_Learner], cfg: TrainConfig, frames: int) -> None:
    """Set every learner's parameter groups to their config lr times :func:`run_lr_factor` at ``frames``."""
    factor = run_lr_factor(cfg, frames)
    for ln in learners:
        set_lr_factor(ln.optim, ln.base_lrs, factor)


def stop_guides_if_due(behaviour: GuidedSwitch, cfg: TrainConfig, frames: int) -> None:
    """From ``collector.guided_stop_frames`` frames on (0: never), the guides start no new walk: their switch
    and approach probabilities become 0 (a walk under way finishes; a resumed run past the stop starts so)."""
    stop = cfg.collector.guided_stop_frames
    if stop > 0 and frames >= stop:
        behaviour.prob = behaviour.approach_prob = 0.0


def guided_leave_max(cfg: TrainConfig, frames: int) -> int | None:
    """GuidedSwitch's ``leave_max`` after ``frames`` frames: None in prefix mode, else the backward schedule."""
    c = cfg.collector
    if c.guided_switch_mode != "backward":
        return None
    return leave_schedule(frames, c.guided_switch_leave_moves, c.guided_switch_leave_frames)


def guided_approach_leave_max(cfg: TrainConfig, frames: int) -> int:
    """GuidedSwitch's ``approach_leave_max`` (L_a) after ``frames`` frames: the approaches' backward schedule."""
    c = cfg.collector
    return leave_schedule(frames, c.guided_approach_leave_moves, c.guided_approach_leave_frames)


def learner_models(models: AgentModels, device: torch.device) -> AgentModels:
    """The models the PPO update trains on ``device`` (the ``device`` key): ``models`` itself where they already
    are there (the CPU path: one set of weights), else a copy moved there. The collector keeps running
    ``models`` on the CPU beside the envs; :func:`copy_weights_` brings them the trained weights."""
    here = next(models.parameters()).device
    return models if here == device else copy.deepcopy(models).to(device)


@torch.no_grad()
def copy_weights_(dst: nn.Module, src: nn.Module) -> None:
    """Copy every parameter and buffer of ``src`` into ``dst``'s own tensors, in place (same layout, any
    devices): the collector's policy (and the async worker's shared copy, through ``update_policy_weights_``)
    keep their storage."""
    theirs = src.state_dict()
    mine = dst.state_dict()
    if theirs.keys() != mine.keys():
        raise RuntimeError("copy_weights_: the two models have different layouts")
    for name, t in mine.items():
        t.copy_(theirs[name])


def _progress(cfg: TrainConfig, frames: int):
    if not cfg.logger.progress_bar:
        return None
    from tqdm import tqdm

    return tqdm(total=cfg.collector.total_frames, initial=frames, unit="frames", dynamic_ncols=True)


def _bonus_gate(cfg: TrainConfig, state: dict | None) -> BonusGate | None:
    """The run's bonus gate (``env.bonus_gate``), with a resumed run's clock and window; None without one."""
    if cfg.env.bonus_gate is None:
        return None
    gate = BonusGate(cfg.env.bonus_gate, cfg.env.bonus_gate_window)
    if state is not None and "bonus_gate" in state:
        gate.load_state_dict(state["bonus_gate"])
    return gate


def _task_priority(cfg: TrainConfig, state: dict | None, env) -> TaskPriority | None:
    """The run's task priority (``collector.task_priority_temperature``) over the tasks of ``env``'s sampler,
    with a resumed run's counts; None without one. A run branched from one without a priority starts from empty
    counts."""
    c = cfg.collector
    if c.task_priority_temperature is None:
        return None
    n = len(belief_transform_of(env, needed_by="the task priority").task_sampler.tasks)
    priority = TaskPriority(n, cfg.env.num_envs, c.task_priority_temperature, c.task_priority_uniform,
                            c.task_priority_window, c.task_priority_prior_episodes)
    if state is not None and "task_priority" in state:
        priority.load_state_dict(state["task_priority"])
    return priority


def apply_task_priority(env, priority: TaskPriority, cfg: TrainConfig, frames: int) -> None:
    """From ``collector.task_priority_start`` frames on, set the priority's weights on the task sampler of
    ``env``'s :class:`~laqbl_rl.transforms.BeliefProgression` (the episodes it resets from now on)."""
    if frames < cfg.collector.task_priority_start:
        return
    sampler = belief_transform_of(env, needed_by="the task priority").task_sampler
    sampler.set_weights(priority.weights.tolist())


def set_bonus_clock(env, frames: int) -> None:
    """Set the bonus schedule's clock of ``env``'s :class:`~laqbl_rl.transforms.BeliefProgression`: the
    episodes it resets from now on pay r~ annealed at ``frames`` (it counts on from there as it steps)."""
    belief = belief_transform_of(env)
    if belief is None:
        raise RuntimeError(f"set_bonus_clock: {type(env).__name__} has no BeliefProgression in its transforms (the "
                           "bonus gate drives the env the trainer built with make_env_for)")
    belief.frames = int(frames)


def _log(logger, frames: int, episodes: dict, losses: dict, fps: float, batch, cfg: TrainConfig,
         bonus_frames: int | None = None, gate: BonusGate | None = None,
         priority: TaskPriority | None = None) -> dict:
    out: dict[str, float] = {"frames": frames, "fps": fps}
    for k, v in episodes.items():
        if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v)):
            out[f"train/{k}" if k != "return_mean" else "return_mean"] = float(v)
    if cfg is not None and cfg.env.bonus_start is not None:  # the schedule: r~ of the episodes reset in this batch
        clock = frames - batch.numel() if bonus_frames is None else bonus_frames  # ungated: the batch's first frame
        out["train/bonus"] = annealed_bonus(clock, cfg.env.bonus, cfg.env.bonus_start, cfg.env.bonus_anneal_frames)
    if gate is not None:  # after this update: the pooled rate, whether the clock ran, the clock
        if not math.isnan(gate.rate):
            out["train/bonus_gate_rate"] = gate.rate
        out["train/bonus_gate_open"] = float(gate.is_open)
        out["train/bonus_clock"] = float(gate.clock)
    if priority is not None:  # after this update: each task's reactive gap and its weight (applied or not yet)
        for k, (g, w) in enumerate(zip(priority.gap.tolist(), priority.weights.tolist(), strict=True)):
            out[f"task_priority/gap_{k}"] = g
            out[f"task_priority/weight_{k}"] = w
    phase = batch.get(keys.PHASE, None)
    if phase is not None and keys.QUERY in batch.keys():
        on_query = phase == QUERY_PHASE
        queries = batch.get(keys.QUERY)[on_query]
        out["train/query_rate"] = float((queries == 1).float().mean()) if on_query.any() else 0.0
    if GUIDED in batch.keys() and phase is not None:  # guided switches: their share of the moves
        on_move = phase == MOVE_PHASE
        out["train/guided_move_share"] = float(batch.get(GUIDED)[on_move].float().mean()) if on_move.any() else 0.0
        if cfg is not None and cfg.collector.guided_switch_mode == "backward":  # L in effect for this batch
            out["train/guided_leave_max"] = float(guided_leave_max(cfg, frames - batch.numel()))
        if cfg is not None and cfg.collector.guided_approach_prob > 0:  # L_a in effect for this batch
            out["train/guided_approach_leave_max"] = float(guided_approach_leave_max(cfg, frames - batch.numel()))
    for key, terms in losses.items():
        for k, v in terms.items():
            out[f"{key}/{k}"] = v
    if cfg is not None and cfg.optim.lr_schedule != "constant":  # the factor this update ran with
        out["train/lr_factor"] = run_lr_factor(cfg, frames - batch.numel())
    if logger is not None and (frames // batch.numel()) % cfg.logger.log_interval == 0:
        for k, v in out.items():
            if k != "frames":
                logger.log_scalar(k, v, step=frames)
    return out
