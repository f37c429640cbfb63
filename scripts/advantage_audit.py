"""What PPO's advantages say at the decision that matters: the moves after an ab reading.

A diagnostic for issue #8 (beyond the paper). PPO started at the cloned reactive policy drifts away from it
(docs/reactivity_log.md). If the recipe's own advantage estimates favour *following* a branch after a Beginner
reading, the drift is what the estimator asks for (a bias); if they favour switching, the drift comes from
elsewhere (the step, interference between the two readings' updates).

It rolls out a checkpoint's policies (sampled, as the collector does) on the config's training env for
``--steps`` steps of ``--num-envs`` envs, cuts the rollout into the trainer's batches (``frames_per_batch /
num_envs`` steps each, bootstrapped at the cut exactly as ``trainer._advantages`` does), and computes each
actor's decision-point advantages with the trainer's own code. For every episode with an ab reading it
takes the action actor's decisions after the reading and groups them by detector kind and by how the
episode ended (``through``: a belief branch of the uncertain disjunct completed; ``switched``: another
disjunct completed; ``other``: timeout, query failure). Per group (JSON, one line):

* ``first_adv``: mean advantage of the first move after the reading (the choice);
* ``sum_adv``: mean sum of the advantages of all its moves after the reading;
* ``ret``: mean return from the reading on (undiscounted); ``value``: the critic at the first move;
* ``moves``: mean number of its moves after the reading (a branch followed at once is a few moves away);
* ``query_adv_q1`` / ``query_adv_q0``: mean query-actor advantage after the reading, when it queried / not.

The groups are by outcome: an episode that began to switch and turned back counts as ``through``, and a
move's advantage carries the luck of the moves after it, so the gap between the groups overstates what the
first move alone is worth; ``scripts/forced_switch.py`` measures that without the selection
(docs/reactivity_log.md, "Starts beside the ab cell, and a switch that is not carried through").

``--interference R``: does an update on one detector's episodes move the choice after the other's reading?
The probe states are the first moves after an ab reading, per detector kind, with the checkpoint's most likely
move there (after a Beginner reading: mostly the switch). From fresh copies of the checkpoint's models, the
action actor takes one PPO update (the trainer's :func:`~laqbl_rl.training.trainer.update_actor`: ``loss.epochs``
passes of minibatches) on ``--sample`` of its decisions drawn from Expert episodes only, from Beginner
episodes only, or from both; ``interference`` reports, per training group and probe kind, the mean change of
the log-probability of that move over ``R`` such updates (each on another draw).

``--truth-probe`` (a checkpoint with ``model.privileged_critic``): does its critic use the truth? At every move
after each reading (``first_only``: the first move alone), the action critic's value with the episode's
``truth_slot`` (``v_truth``) and with the mark moved to the other of the belief's two heaviest slots
(``v_swapped``), per detector kind, and the mean and mean absolute value of V(truth on the heaviest slot) -
V(truth on the second) (``v_heavy_minus_light``, ``abs_diff``). At the first move of an agent that picks a
branch at random they should be near 0 whatever the critic knows (the outcome does not depend on which branch
is true); on the way to a branch's goal, a critic that uses the truth tells the two apart (``abs_diff`` > 0).

    .venv/bin/python scripts/advantage_audit.py --checkpoint runs/bc/fig3b_ours_seed0_reactive_critic.pt \
        env.num_envs=64 --steps 1024
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import torch
import yaml
from tensordict.nn import InteractionType, set_interaction_type

from laqbl_rl import keys
from laqbl_rl.methods import MOVE_PHASE, QUERY_PHASE
from laqbl_rl.training import from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint, load_models
from laqbl_rl.training.trainer import _advantages, _make_learners, _minibatch_keys, update_actor
from laqbl_rl.transforms import BEGINNER, EXPERT

KINDS = {EXPERT: "expert", BEGINNER: "beginner"}


def rollout_advantages(cfg, models, env, steps: int):
    """Roll out ``steps`` steps of ``env`` (the config's env stack) and return the rollout [B, T] with
    ``<key>_advantage`` / ``_value`` / ``_value_target`` / ``_valid`` of every actor."""
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM):
        td = env.rollout(steps, models.policy, break_when_any_done=False, auto_reset=True)
    learners = _make_learners(cfg, models)
    chunk = cfg.collector.frames_per_batch // cfg.env.num_envs
    parts = []
    for start in range(0, steps - chunk + 1, chunk):
        part = td[:, start:start + chunk].clone()
        for ln in learners:
            valid = _advantages(part, ln, cfg)
            part.set(f"{ln.key}_valid", valid)
        parts.append(part)
    return torch.cat(parts, dim=1)


def audit(td) -> dict:
    """Group the action actor's post-reading decisions by detector kind and outcome (module docstring)."""
    b, t = td.shape
    phase = td.get(keys.PHASE)
    nxt = td.get("next")
    kind = nxt.get(keys.DETECTOR_KIND).reshape(b, t)
    reward = nxt.get(keys.REWARD).reshape(b, t)
    through = nxt.get(keys.COMPLETED_UNCERTAIN).reshape(b, t)
    failed = nxt.get(keys.QUERY_FAILED).reshape(b, t)
    term = nxt.get(keys.TERMINATED).reshape(b, t)
    adv = td.get(f"{keys.ACTION}_advantage").reshape(b, t)
    val = td.get(f"{keys.ACTION}_value").reshape(b, t)
    valid = td.get(f"{keys.ACTION}_valid").reshape(b, t)
    qadv = td.get(f"{keys.QUERY}_advantage").reshape(b, t)
    qvalid = td.get(f"{keys.QUERY}_valid").reshape(b, t)
    query = td.get(keys.QUERY).reshape(b, t)
    groups: dict = defaultdict(lambda: defaultdict(list))
    for i, start, read, s in episodes_with_reading(td):
        if s is None or start == 0:  # unfinished, or cut by the rollout's start: left out
            continue
        outcome = "through" if through[i, s] else ("switched" if term[i, s] and not failed[i, s] else "other")
        g = groups[(KINDS.get(int(kind[i, s]), str(int(kind[i, s]))), outcome)]
        moves = [u for u in range(read + 1, s + 1) if phase[i, u] == MOVE_PHASE and valid[i, u]]
        qs = [u for u in range(read + 1, s + 1) if phase[i, u] == QUERY_PHASE and qvalid[i, u]]
        g["n"].append(1.0)
        g["moves"].append(float(len(moves)))
        g["ret"].append(float(reward[i, read + 1:s + 1].sum()))
        if moves:
            g["first_adv"].append(float(adv[i, moves[0]]))
            g["value"].append(float(val[i, moves[0]]))
            g["sum_adv"].append(float(adv[i, moves].sum()))
        g["query_adv_q1"] += [float(qadv[i, u]) for u in qs if query[i, u] == 1]
        g["query_adv_q0"] += [float(qadv[i, u]) for u in qs if query[i, u] == 0]
    out = {}
    for (k, o), g in sorted(groups.items()):
        out[f"{k}/{o}"] = {name: (len(v) if name == "n" else (sum(v) / len(v) if v else None))
                           for name, v in g.items()}
    return out


def episodes_with_reading(td):
    """``(env, start, reading, end)`` of every episode in the rollout [B, T] with an ab reading: its first
    step, the step of its first reading (``uncertain_query_count`` rises) and its last step (``None``: it
    runs past the rollout's end). An episode that began before the rollout has ``start`` 0."""
    b, t = td.shape
    nxt = td.get("next")
    abq = nxt.get(keys.UNCERTAIN_QUERY_COUNT).reshape(b, t)
    done = nxt.get(keys.DONE).reshape(b, t)
    for i in range(b):
        start, read = 0, None
        for s in range(t):
            if read is None and abq[i, s] > (abq[i, s - 1] if s > start else 0):
                read = s
            if done[i, s] or s == t - 1:
                if read is not None:
                    yield i, start, read, (s if done[i, s] else None)
                start, read = s + 1, None


def first_moves_after_reading(td) -> dict[str, list[tuple[int, int]]]:
    """Per detector kind, the ``(env, step)`` of the first move after each episode's first ab reading."""
    b, t = td.shape
    phase = td.get(keys.PHASE)
    kind = td.get("next").get(keys.DETECTOR_KIND).reshape(b, t)
    out: dict = defaultdict(list)
    for i, _start, read, end in episodes_with_reading(td):
        last = t - 1 if end is None else end
        move = next((u for u in range(read + 1, last + 1) if phase[i, u] == MOVE_PHASE), None)
        if move is not None:
            out[KINDS.get(int(kind[i, move]), "other")].append((i, move))
    return out


def _log_probs(ln, head, rows) -> torch.Tensor:
    """log pi(. | s) [N, moves] of the action actor (trunk ``ln.trunk``, logits module ``head``) on ``rows``."""
    with torch.no_grad():
        x = ln.trunk(rows.select(*ln.trunk.in_keys).clone())
        return torch.log_softmax(head(x).get(f"{keys.ACTION}_logits"), -1)


def interference(cfg, state, path, td, repeats: int, sample: int, seed: int) -> dict:
    """``--interference`` (module docstring): mean change of log pi(probe move) per training group and probe kind."""
    torch.manual_seed(seed)
    env = make_env_for(cfg, 1, seed, map_seed=cfg.training_map_seed)

    def fresh():
        models = build_models(cfg, env)
        load_models(models, state, path)
        ln = next(x for x in _make_learners(cfg, models) if x.key == keys.ACTION)
        return ln, models.policies[keys.ACTION].get_policy_head().module[0]  # the logits module

    ln, head = fresh()
    probes = {}
    for k, steps in first_moves_after_reading(td).items():
        if k in ("expert", "beginner") and steps:
            rows = td[torch.tensor([i for i, _ in steps]), torch.tensor([s for _, s in steps])]
            lp = _log_probs(ln, head, rows)
            probes[k] = (rows, lp.argmax(-1, keepdim=True), lp)
    own = (td.get(keys.PHASE) == MOVE_PHASE) & td.get(f"{keys.ACTION}_valid")
    kind = td.get(keys.DETECTOR_KIND)
    pools = {"expert": own & (kind == EXPERT), "beginner": own & (kind == BEGINNER), "both": own}
    data = td.select(*_minibatch_keys(ln)).reshape(-1)
    out = {}
    for group, mask in pools.items():
        idx = mask.reshape(-1).nonzero().squeeze(-1)
        deltas: dict = defaultdict(list)
        for _ in range(repeats):
            ln_g, head_g = fresh()
            update_actor(ln_g, data[idx[torch.randperm(idx.numel())[:sample]]], cfg)
            for k, (rows, mode, old) in probes.items():
                new = _log_probs(ln_g, head_g, rows)
                deltas[k].append(float((new.gather(-1, mode) - old.gather(-1, mode)).mean()))
        out[group] = {"decisions": int(min(sample, idx.numel())),
                      **{f"dlogp_{k}": sum(v) / len(v) for k, v in deltas.items()}}
    out["probes"] = {k: int(rows.shape[0]) for k, (rows, _m, _lp) in probes.items()}
    out["probe_p_mode"] = {k: float(lp.gather(-1, mode).exp().mean()) for k, (_r, mode, lp) in probes.items()}
    env.close()
    return out


def _value_with_truth_at(critic, rows, slot, value_key) -> torch.Tensor:
    """The critic's values [N] on ``rows`` with ``truth_slot`` marking ``slot`` [N] alone."""
    r = rows.clone()
    r.set(keys.TRUTH_SLOT, torch.nn.functional.one_hot(slot, r.get(keys.TRUTH_SLOT).shape[-1]).bool())
    with torch.no_grad():
        return critic(r).get(value_key).reshape(-1)


def truth_probe(models, td) -> dict:
    """``--truth-probe`` (module docstring): the action critic's values with the truth's slot as it was and moved."""
    critic = models.policies[keys.ACTION].get_value_operator()
    value_key = f"{keys.ACTION}_value"
    phase = td.get(keys.PHASE)
    kind = td.get("next").get(keys.DETECTOR_KIND)
    every: dict = defaultdict(list)
    for i, _start, read, end in episodes_with_reading(td):
        last = td.shape[1] - 1 if end is None else end
        moves = [u for u in range(read + 1, last + 1) if phase[i, u] == MOVE_PHASE]
        every[KINDS.get(int(kind[i, read]), "other")] += [(i, u) for u in moves]
    out = {}
    groups = {**{f"{k}/first_only": v for k, v in first_moves_after_reading(td).items()}, **every}
    for k, steps in sorted(groups.items()):
        if not steps:
            continue
        rows = td[torch.tensor([i for i, _ in steps]), torch.tensor([s for _, s in steps])].clone()
        w = rows.get(keys.BELIEF_WEIGHTS).masked_fill(~rows.get(keys.BELIEF_MASK), -1.0)
        two = w.topk(2, dim=-1).indices  # [N, 2]: the heaviest slot, then the second
        keep = (w.gather(-1, two) > 0).all(-1)  # two filled slots
        rows, two = rows[keep], two[keep]
        if rows.shape[0] == 0:
            continue
        marks = rows.get(keys.TRUTH_SLOT)
        on_heavy = marks.gather(-1, two[:, :1]).squeeze(-1)

        v_heavy, v_light = (_value_with_truth_at(critic, rows, slot, value_key) for slot in (two[:, 0], two[:, 1]))
        with torch.no_grad():
            v_truth = critic(rows.clone()).get(value_key).reshape(-1)
        v_swapped = torch.where(on_heavy, v_light, v_heavy)
        out[k] = {"n": int(rows.shape[0]), "truth_on_heaviest": float(on_heavy.float().mean()),
                  "v_truth": float(v_truth.mean()), "v_swapped": float(v_swapped.mean()),
                  "v_heavy_minus_light": float((v_heavy - v_light).mean()),
                  "abs_diff": float((v_heavy - v_light).abs().mean())}
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--steps", type=int, default=1024, help="rollout length per env")
    p.add_argument("--seed", type=int, default=777)
    p.add_argument("--interference", type=int, default=0, metavar="R",
                   help="also measure how one update on each detector's episodes moves the choice (R repeats)")
    p.add_argument("--sample", type=int, default=1024, help="decisions per --interference update (one batch's)")
    p.add_argument("--truth-probe", action="store_true",
                   help="a model.privileged_critic checkpoint: its critic's values with the truth moved (docstring)")
    p.add_argument("overrides", nargs="*", help="config overrides (key=value) on the checkpoint's config")
    a = p.parse_args(argv)
    state = load_checkpoint(a.checkpoint)
    d = state["config"]
    for o in a.overrides:
        key, _, value = o.partition("=")
        sect, _, name = key.partition(".")
        if not value or sect not in d or not name:
            p.error(f"override {o!r}: write group.key=value, e.g. loss.entropy_coeff=0")
        d[sect][name] = yaml.safe_load(value)  # a number, true/false, null or a string, as Hydra reads it
    cfg = from_dict(d)
    torch.manual_seed(a.seed)
    env = make_env_for(cfg, cfg.env.num_envs, a.seed, map_seed=cfg.training_map_seed)
    models = build_models(cfg, env)
    load_models(models, state, a.checkpoint)
    td = rollout_advantages(cfg, models, env, a.steps)
    env.close()
    out = {"checkpoint": a.checkpoint, "frames": state.get("frames"), "steps": a.steps,
           "num_envs": cfg.env.num_envs, **audit(td)}
    if a.truth_probe:
        if not cfg.model.privileged_critic:
            p.error(f"--truth-probe needs a checkpoint trained with model.privileged_critic=true; {a.checkpoint} "
                    "was not (its critic does not read the truth)")
        out["truth_probe"] = truth_probe(models, td)
    if a.interference:
        out["interference"] = interference(cfg, state, a.checkpoint, td, a.interference, a.sample, a.seed)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
