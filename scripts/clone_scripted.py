"""Behaviour cloning of a scripted policy into a run's models: can the architecture represent it?

A diagnostic for issue #8 (beyond the paper). PPO on the whole task space does not find the reactive
behaviour; this asks the prior question: given the right actions as labels, do the method's models
(state CNN + belief-LTL embedding E^a / E^q + MLP heads, exactly what ``recipes/train_grid.py`` builds
for the composed config) learn to *represent* the scripted ``reactive`` policy (README "The objective
check") over the task space, and how well? If they do, what PPO lacks is finding the behaviour, not
expressing it; if they do not, the representation is the bottleneck, and variants (``model.*`` keys)
can be compared in minutes here instead of hours of PPO.

Method: DAgger (Ross, Gordon and Bagnell 2011). Round ``i`` runs ``--steps`` steps of ``--num-envs`` envs
of the config's env stack (the training map, ``map_seed`` = the config's seed), acting at each step with the
scripted policy with probability ``beta_i`` (linear from 1 at round 0 to 0 at ``--beta-rounds``) and with
the learned policies (sampled) otherwise; every visited state is labelled with the scripted policy's
decision (its move on move steps, its query decision on query steps). The learners then take
``--grad-steps`` Adam steps of cross-entropy on minibatches of ``--minibatch`` drawn from all labelled
states so far (the last ``--buffer`` of each phase). Once beta is 0 the episodes are the learners' own, and
each critic *head* (not the trunk it shares with its actor) also takes ``--critic-steps`` steps of
regression on the round's Monte Carlo returns (the trainer's decision clock, ``loss.gamma`` and
``loss.discount``), so that a PPO run started from the checkpoint (``init_from=``) has critics that fit.

Logged per round (stdout, and ``--log`` as JSON lines): beta, the learners' disagreement with the labels on
the round's *new* states before training on them (the on-policy error), the loss, and the executed
episodes' metrics (return, success, Expert P(wrong | through), Beginner switched, ...).

Writes a laqbl_rl checkpoint (``--out``: the models, frames 0, the composed config), so that
``python -m laqbl_rl.evaluate --checkpoint OUT`` evaluates the cloned policies and ``init_from=OUT`` starts
a PPO run from them.

    .venv/bin/python scripts/clone_scripted.py +experiment=fig3b seed=0 --rounds 60 --out runs/bc/fig3b_seed0.pt
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from laqbl_rl import keys
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.metrics import EpisodeMetrics
from laqbl_rl.policies import ScriptedPolicy
from laqbl_rl.policies.scripted import SCRIPTED_POLICIES
from laqbl_rl.training import compose_recipe, from_dict
from laqbl_rl.training.advantage import decision_point_gae
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint, load_models, save_checkpoint
from laqbl_rl.training.config import to_dict

RECIPES = Path(__file__).resolve().parents[1] / "recipes"


def compose_config(overrides: list[str]):
    """The training config of ``recipes/config_grid.yaml`` with Hydra ``overrides``, as ``train_grid.py`` has it."""
    return from_dict(compose_recipe(RECIPES, "config_grid", overrides, job_name="clone"))


class Learner:
    """One actor (trunk + actor head of an ``ActorValueOperator``), its labels' key and its Adam."""

    def __init__(self, op, key: str, phase: int, lr: float):
        self.key, self.phase = key, phase
        self.trunk = op.module[0]
        self.in_keys = list(self.trunk.in_keys)  # what the trunk reads (observation and belief keys)
        self.logits = op.get_policy_head().module[0]  # TensorDictModule: features -> <key>_logits
        params = list(self.trunk.parameters()) + list(self.logits.parameters())
        self.optim = torch.optim.Adam(params, lr=lr)
        self.value_head = op.get_value_head()  # ValueOperator: features -> <key>_value
        self.value_optim = torch.optim.Adam(self.value_head.parameters(), lr=lr)
        self.buffer: TensorDict | None = None

    def features(self, td: TensorDict) -> TensorDict:
        td = td.select(*self.in_keys).clone(False)
        with torch.no_grad():
            self.trunk(td)
        return td

    def values_of_features(self, feats: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            return self.value_head(feats.clone(False)).get(f"{self.key}_value").reshape(-1)

    def fit_critic(self, traj: dict, gamma: float, discount: str, steps: int, minibatch: int) -> float:
        """Regress the critic head (not the shared trunk: the actor's features stay as cloned) on the Monte
        Carlo returns of ``traj`` on this actor's decision clock (decision-point GAE with lambda 1, the
        trainer's scheme; the round's last decisions bootstrapped with the critic). Returns the mean loss."""
        inputs, phase = traj["inputs"], traj["phase"]
        b, t = phase.shape
        own = phase == self.phase
        value = torch.zeros(b * t)
        rows = own.reshape(-1).nonzero().squeeze(-1)
        feats = self.features(inputs.reshape(-1)[rows])  # the trunk once per own step: values, then inputs
        value[rows] = self.values_of_features(feats)
        last_inputs, last_phase = traj["last"]
        next_own = last_phase == self.phase
        next_value = torch.zeros(b)
        if next_own.any():
            next_value[next_own] = self.values_of_features(self.features(last_inputs[next_own]))
        _adv, target, valid = decision_point_gae(traj["reward"], traj["done"], own, value.reshape(b, t), next_value,
                                                 next_own, gamma, 1.0, discount)
        data = feats[valid.reshape(-1)[rows]]
        data.set("target", target.reshape(-1)[rows][valid.reshape(-1)[rows]])
        total = 0.0
        for _ in range(steps):
            mb = data[torch.randint(data.shape[0], (min(minibatch, data.shape[0]),))]
            pred = self.value_head(mb.clone(False)).get(f"{self.key}_value").reshape(-1)
            loss = torch.nn.functional.mse_loss(pred, mb.get("target"))
            self.value_optim.zero_grad()
            loss.backward()
            self.value_optim.step()
            total += float(loss.detach())
        return total / max(steps, 1)

    def logits_of(self, td: TensorDict) -> torch.Tensor:
        td = td.select(*self.in_keys).clone(False)
        self.trunk(td)
        self.logits(td)
        return td.get(f"{self.key}_logits")

    def add(self, samples: TensorDict, capacity: int) -> None:
        self.buffer = samples if self.buffer is None else torch.cat([self.buffer, samples])[-capacity:]

    def train(self, steps: int, minibatch: int) -> float:
        total = 0.0
        n = self.buffer.shape[0]
        for _ in range(steps):
            mb = self.buffer[torch.randint(n, (min(minibatch, n),))]
            loss = torch.nn.functional.cross_entropy(self.logits_of(mb), mb.get("label"))
            self.optim.zero_grad()
            loss.backward()
            self.optim.step()
            total += float(loss.detach())
        return total / max(steps, 1)


def run_round(env, td, scripted, policy, learners, beta: float, steps: int, metrics: EpisodeMetrics):
    """``steps`` env steps acting with the beta-mixture. Returns (next td, {phase: labelled states},
    trajectory): the trajectory holds ``inputs`` [B, T] (the trunks' input keys), ``phase``, ``reward``,
    ``done`` [B, T] and ``last`` (the inputs and phase of the state after the last step)."""
    b = env.batch_size[0]
    input_keys = list(dict.fromkeys(k for ln in learners for k in ln.in_keys))
    labelled = {ln.phase: [] for ln in learners}
    inputs, phases, rewards, dones = [], [], [], []
    for _ in range(steps):
        scripted(td)
        label = {ln.key: td.get(ln.key).clone() for ln in learners}
        phase = td.get(keys.PHASE)
        step_inputs = td.select(*input_keys).clone()
        inputs.append(step_inputs)
        phases.append(phase.clone())
        for ln in learners:
            rows = phase == ln.phase
            if rows.any():
                s = step_inputs[rows]  # indexing by a mask copies
                s.set("label", label[ln.key][rows])
                labelled[ln.phase].append(s)
        with torch.no_grad():
            policy(td)
        own = torch.rand(b) < beta
        for key, value in label.items():
            td.set(key, torch.where(own, value, td.get(key)))
        out, td = env.step_and_maybe_reset(td)
        nxt = out.get("next")
        metrics.update(nxt, phase == MOVE_PHASE)
        rewards.append(nxt.get(keys.REWARD).reshape(b))
        dones.append(nxt.get(keys.DONE).reshape(b))
    traj = {"inputs": torch.stack(inputs, 1), "phase": torch.stack(phases, 1), "reward": torch.stack(rewards, 1),
            "done": torch.stack(dones, 1), "last": (td.select(*input_keys).clone(), td.get(keys.PHASE).clone())}
    return td, {p: torch.cat(v) for p, v in labelled.items() if v}, traj


def disagreement(ln: Learner, samples: TensorDict) -> float:
    with torch.no_grad():
        pred = ln.logits_of(samples).argmax(-1)
    return float((pred != samples.get("label")).float().mean())


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*",
                   help="Hydra overrides of recipes/config_grid.yaml (e.g. +experiment=fig3b seed=0)")
    p.add_argument("--behaviour", default="reactive", choices=SCRIPTED_POLICIES)
    p.add_argument("--rounds", type=int, default=60)
    p.add_argument("--beta-rounds", type=int, default=20, help="beta falls linearly from 1 to 0 over these rounds")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=128, help="env steps per env per round")
    p.add_argument("--grad-steps", type=int, default=100, help="Adam steps per learner per round")
    p.add_argument("--minibatch", type=int, default=256)
    p.add_argument("--buffer", type=int, default=200_000, help="labelled states kept per phase")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--critic-steps", type=int, default=50,
                   help="Adam steps per critic head per round once beta is 0 (0: critics not trained)")
    p.add_argument("--init", default=None, help="start from this checkpoint's models (same config)")
    p.add_argument("--out", required=True, help="checkpoint to write")
    p.add_argument("--log", default=None, help="JSON lines, one per round")
    p.add_argument("--save-every", type=int, default=10, help="write --out every this many rounds (and at the end)")
    args = p.parse_args(argv)
    for name in ("rounds", "num_envs", "steps", "minibatch", "buffer", "save_every"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be >= 1")
    if args.beta_rounds < 1 or args.grad_steps < 0 or args.critic_steps < 0 or not args.lr > 0:
        raise SystemExit("--beta-rounds must be >= 1, --grad-steps and --critic-steps >= 0 and --lr > 0")
    out = Path(args.out)
    if out.exists():
        raise SystemExit(f"{out} exists: pass another --out (nothing is overwritten)")

    cfg = compose_config(args.overrides)
    if cfg.env.name != "grid" or cfg.method != "ours":
        raise SystemExit("clone_scripted.py clones into the grid's `ours` models (method=ours, the grid env)")
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    env = make_env_for(cfg, args.num_envs, cfg.seed + 77, map_seed=cfg.training_map_seed)
    models = build_models(cfg, env)
    if args.init:
        load_models(models, load_checkpoint(args.init), args.init)
    scripted = ScriptedPolicy(env, args.behaviour)
    learners = [Learner(models.policies[k], k, phase, args.lr) for k, phase in models.phases.items()]
    policy = models.policy
    td = env.reset()
    t0 = time.perf_counter()
    for r in range(args.rounds):
        beta = max(0.0, 1.0 - r / args.beta_rounds)
        metrics = EpisodeMetrics(args.num_envs)
        with set_interaction_type(InteractionType.RANDOM):
            td, new, traj = run_round(env, td, scripted, policy, learners, beta, args.steps, metrics)
        row = {"round": r, "beta": beta, "time_s": round(time.perf_counter() - t0, 1)}
        for ln in learners:
            if ln.phase not in new:
                continue
            row[f"{ln.key}/disagreement"] = disagreement(ln, new[ln.phase])
            ln.add(new[ln.phase], args.buffer)
            row[f"{ln.key}/loss"] = ln.train(args.grad_steps, args.minibatch)
            row[f"{ln.key}/buffer"] = ln.buffer.shape[0]
            if beta == 0.0 and args.critic_steps:  # the learners' own episodes: their returns are the targets
                row[f"{ln.key}/critic_loss"] = ln.fit_critic(traj, cfg.loss.gamma, cfg.loss.discount,
                                                             args.critic_steps, args.minibatch)
        summary = metrics.summary()
        for k in ("episodes", "return_mean", "success_rate", "reactivity_accuracy", "expert/queried_ab",
                  "expert/wrong_after_through", "beginner/switched_after_ab", "queries_mean"):
            if k in summary:
                v = summary[k]
                row[k] = None if v is None or (isinstance(v, float) and math.isnan(v)) else v
        print(json.dumps(row), flush=True)
        if args.log:
            with open(args.log, "a") as log:
                log.write(json.dumps(row) + "\n")
        if (r + 1) % args.save_every == 0 or r + 1 == args.rounds:
            save_checkpoint(out, {"models": models.state_dict(), "frames": 0, "updates": 0, "config": to_dict(cfg),
                                  "cloned_from": args.behaviour, "rounds": r + 1})
            print(f"wrote {out} after {r + 1} rounds", flush=True)


if __name__ == "__main__":
    main()
