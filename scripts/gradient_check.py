"""Is the trainer's policy-gradient estimate an ascent direction of its own objective, at a checkpoint?

A diagnostic for issue #8 (beyond the paper). PPO started at the cloned reactive policy lowers both the return
and the discounted return it optimises (docs/reactivity_log.md). Either the update's *estimate* of the gradient
points the wrong way (a bias in the advantages or the credit assignment between the two actors), or the
estimate is right and what PPO does with it (steps, epochs, Adam, the shared trunks) is what erodes.

Method: roll out the checkpoint's policies (sampled) on the training env for ``--steps`` steps of
``--num-envs`` envs in one batch, compute each actor's decision-point advantages with the trainer's code at
``lambda = 1`` (Monte Carlo: only the batch's last decisions are bootstrapped), and the plain policy gradient
``g = mean over each actor's decisions of A * grad log pi(a | s)`` (no normalisation, no clipping, no
entropy) on the actors' parameters (trunk and actor head; the critic heads are left out). Then, for each
``--alphas`` value, move the parameters by ``alpha * g / |g|`` (plain gradient ascent, no optimizer) and
evaluate the moved policies on ``--episodes`` episodes of a test seed (the same seed for every alpha: common
random numbers), with the training discount. One JSON line per alpha: the undiscounted and discounted return,
RCT, the Beginner switch, queries. A correct estimate raises the discounted return for small alpha > 0 and
lowers it for alpha < 0.

    .venv/bin/python scripts/gradient_check.py --checkpoint runs/bc/fig3b_ours_seed0_reactive_critic.pt \
        --alphas -0.3 0 0.3 --episodes 2000
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
from dataclasses import replace
from pathlib import Path

import torch

from laqbl_rl import keys
from laqbl_rl.evaluate import evaluate
from laqbl_rl.training import from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint, load_models, sampling_policy

_spec = importlib.util.spec_from_file_location("advantage_audit", Path(__file__).with_name("advantage_audit.py"))
_audit = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_audit)

REPORT = ("return_mean", "discounted_return_mean", "reactivity_accuracy", "beginner/switched_after_ab",
          "expert/through_after_ab", "queries_mean", "end/timeout", "end/wrong_branch")


def actor_parameters(models) -> list[torch.nn.Parameter]:
    """Trunk and actor-head parameters of every actor (the critic heads are not part of the policy)."""
    params = []
    for op in models.policies.values():
        params += list(op.module[0].parameters()) + list(op.get_policy_head().parameters())
    return list({id(p): p for p in params}.values())


def policy_gradient(models, td, actors=None) -> list[torch.Tensor]:
    """Sum over ``actors`` (action keys; None: all) of the gradient of mean(A * log pi(a | s)) over each
    actor's own, complete decisions, on :func:`actor_parameters` (zero where no chosen actor reaches)."""
    params = actor_parameters(models)
    for p in params:
        p.grad = None
    for key, phase in models.phases.items():
        if actors is not None and key not in actors:
            continue
        own = td.get(f"{key}_valid") & ((td.get(keys.PHASE) == phase) if phase is not None else True)
        rows = td[own]
        op = models.policies[key]
        feats = op.module[0](rows.select(*op.module[0].in_keys).clone())
        logp = op.get_policy_head().get_dist(feats).log_prob(rows.get(key))
        adv = rows.get(f"{key}_advantage").reshape(-1)
        (-(adv * logp).mean()).backward()
    # backward() gave the gradient of the loss -mean(A log pi): the policy gradient is its negative
    return [-p.grad.detach().clone() if p.grad is not None else torch.zeros_like(p) for p in params]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=1024, help="rollout length per env (one batch)")
    p.add_argument("--alphas", type=float, nargs="+", default=[-0.3, 0.0, 0.3])
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--seed", type=int, default=777, help="rollout seed")
    p.add_argument("--test-seed", type=int, default=10000)
    p.add_argument("--actors", nargs="+", default=None, help="action keys whose gradient moves (default: all)")
    p.add_argument("--ppo-update", action="store_true",
                   help="also take one trainer update (ppo_step on one batch of the checkpoint's own batch shape) "
                        "from the checkpoint and report its length, its cosine with the gradient, and the "
                        "evaluation after it and after a gradient step of the same length")
    p.add_argument("--update-envs", type=int, default=64, help="envs of that batch (the from-clone runs' 64)")
    a = p.parse_args(argv)
    if a.num_envs < 1 or a.steps < 2 or a.episodes < 1:
        p.error("--num-envs, --episodes must be >= 1 and --steps >= 2")
    state = load_checkpoint(a.checkpoint)
    d = copy.deepcopy(state["config"])  # the checkpoint's own stays as trained (one_ppo_update reads it)
    d["env"]["num_envs"] = a.num_envs
    d["collector"]["frames_per_batch"] = a.num_envs * a.steps  # one batch: bootstrapped only at its end
    d["loss"]["lmbda"] = 1.0
    cfg = from_dict(d)
    torch.manual_seed(a.seed)
    env = make_env_for(cfg, a.num_envs, a.seed, map_seed=cfg.training_map_seed)
    models = build_models(cfg, env)
    load_models(models, state, a.checkpoint)
    td = _audit.rollout_advantages(cfg, models, env, a.steps)
    env.close()
    grads = policy_gradient(models, td, a.actors)
    norm = float(torch.sqrt(sum((g**2).sum() for g in grads)))
    start = [p.detach().clone() for p in actor_parameters(models)]
    pnorm = float(torch.sqrt(sum((x**2).sum() for x in start)))
    def score(params) -> dict:
        with torch.no_grad():
            for p_, x in zip(actor_parameters(models), params):
                p_.copy_(x)
        eval_env = make_env_for(cfg, 64, a.test_seed, map_seed=cfg.training_map_seed)
        s = evaluate(eval_env, sampling_policy(models.policy), a.episodes, gamma=cfg.loss.gamma,
                     discount=cfg.loss.discount, seed=a.test_seed)
        eval_env.close()
        return {k: s.get(k) for k in REPORT}

    info = {"actors": a.actors or sorted(models.phases), "grad_norm": norm, "param_norm": pnorm,
            "rollout_frames": td.numel()}
    for alpha in a.alphas:
        moved = [x + alpha * g / max(norm, 1e-12) for x, g in zip(start, grads)]
        print(json.dumps({"alpha": alpha, **info, **score(moved)}), flush=True)
    if a.ppo_update:
        print(json.dumps(one_ppo_update(a, state, start, grads, norm, score)), flush=True)


def one_ppo_update(a, state, start, grads, norm, score) -> dict:
    """One ``ppo_step`` from the checkpoint on a batch of its own training shape; its length, its cosine with
    the policy gradient of the big rollout, and the evaluation after it and after a gradient step as long."""
    from laqbl_rl.training import trainer as tm

    cfg = from_dict(state["config"])
    cfg = replace(cfg, env=replace(cfg.env, num_envs=a.update_envs),
                  collector=replace(cfg.collector, async_collection=False))
    env = make_env_for(cfg, cfg.env.num_envs, a.seed + 1, map_seed=cfg.training_map_seed)
    models = build_models(cfg, env)
    load_models(models, state, a.checkpoint)
    learners = tm._make_learners(cfg, models)
    collector = tm.make_collector(cfg, env, models.policy, cfg.collector.frames_per_batch, seed=a.seed + 1)
    try:
        batch = next(iter(collector))
    finally:
        collector.shutdown()
    batch = batch.reshape(cfg.env.num_envs, -1) if batch.ndim == 1 else batch
    tm.ppo_step(batch, learners, cfg)
    after = [p.detach().clone() for p in actor_parameters(models)]
    step = [y - x for x, y in zip(start, after)]
    length = float(torch.sqrt(sum((d**2).sum() for d in step)))
    cos = float(sum((d * g).sum() for d, g in zip(step, grads)) / max(length * norm, 1e-12))
    along = [x + length * g / max(norm, 1e-12) for x, g in zip(start, grads)]
    return {"ppo_update": {"frames": batch.numel(), "length": length, "cosine_with_gradient": cos},
            "after_ppo_update": score(after), "after_gradient_step_of_that_length": score(along)}


if __name__ == "__main__":
    main()
