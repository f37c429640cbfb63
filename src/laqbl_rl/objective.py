"""The objective check: which behaviour does a training config reward? (README, "The objective check")

The discounted value, from the episode start, of the scripted reference policies (``through``, ``avoid``,
``reactive``, ``switch``: :mod:`laqbl_rl.policies.scripted`) under the discount the trainer uses. If the
paper's reactive behaviour is not worth clearly more than going through the uncertain disjunction or
around it, no amount of training will find it: the agent learns what its objective rewards.

    python -m laqbl_rl.objective                       # the training default: gamma 0.99 per decision
    python -m laqbl_rl.objective --p-expert 0.0 --discounts 0.94:per_decision 0.97:per_step

**Common random numbers.** Each of the ``episodes`` envs runs exactly one episode, so every policy sees
the same tasks, the same ab truths and the same detector kinds (they are drawn at reset, before any
policy acts): the *differences* between the policies' values are measured with far less noise than the
values themselves.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import torch

from . import keys
from .methods import MOVE_PHASE
from .policies.scripted import SCRIPTED_POLICIES, ScriptedPolicy
from .training.advantage import DISCOUNT_MODES
from .training.config import LossConfig

__all__ = ["DEFAULT_DISCOUNT", "discounted_values", "objective_table"]

#: the trainer's default discount (gamma, clock)
DEFAULT_DISCOUNT = (LossConfig().gamma, LossConfig().discount)


@torch.no_grad()
def discounted_values(env, policy, discounts: Sequence[tuple[float, str]], max_steps: int = 10_000) -> dict:
    """Run ``policy`` until each env of the batched ``env`` finished one episode.

    Returns ``{"return": mean undiscounted return, (gamma, clock): mean discounted return, ...}``: the
    reward of env step ``t`` is discounted by ``gamma ** t`` (``per_step``) or by ``gamma ** (k - 1)``
    with ``k`` the action policy's decisions (``phase`` 0 steps) up to and including ``t``
    (``per_decision``, the trainer's semi-MDP clock: see :mod:`laqbl_rl.training.advantage`).
    """
    for g, clock in discounts:
        if clock not in DISCOUNT_MODES or not 0.0 < g <= 1.0:
            raise ValueError(f"discount ({g}, {clock!r}): gamma in (0, 1] and a clock in {DISCOUNT_MODES}")
    b = env.batch_size[0]
    gammas = torch.tensor([g for g, _ in discounts], dtype=torch.float64)  # [D]
    per_step = torch.tensor([c == "per_step" for _, c in discounts])
    ret = torch.zeros(b, dtype=torch.float64)
    dret = torch.zeros(b, len(discounts), dtype=torch.float64)
    steps = torch.zeros(b, dtype=torch.float64)
    decisions = torch.zeros(b, dtype=torch.float64)
    active = torch.ones(b, dtype=torch.bool)
    td = env.reset()
    for _ in range(max_steps):
        td = policy(td)
        phase = td.get(keys.PHASE, None)
        decisions += 1.0 if phase is None else (phase == MOVE_PHASE).double()
        out, td = env.step_and_maybe_reset(td)
        nxt = out.get("next")
        r = nxt.get(keys.REWARD).reshape(b).double() * active
        exponent = torch.where(per_step, steps.unsqueeze(-1), (decisions - 1.0).clamp(min=0.0).unsqueeze(-1))
        ret += r
        dret += gammas.unsqueeze(0) ** exponent * r.unsqueeze(-1)
        steps += 1.0
        active &= ~nxt.get(keys.DONE).reshape(b)
        if not active.any():
            break
    else:
        raise RuntimeError(f"not every episode ended within {max_steps} steps")
    out = {"return": float(ret.mean())}
    for j, d in enumerate(discounts):
        out[tuple(d)] = float(dret[:, j].mean())
    return out


def objective_table(discounts: Sequence[tuple[float, str]] = (DEFAULT_DISCOUNT,), episodes: int = 1000,
                    seed: int = 4242, policies: Sequence[str] = SCRIPTED_POLICIES, env: str = "grid",
                    **env_options) -> dict[str, dict]:
    """``{policy: discounted_values(...)}`` for each scripted policy on the same ``episodes`` episodes.

    ``env_options`` go to the env factory (``make_grid_env`` / ``make_pipe_env``: ``p_expert``,
    ``query_failure_prob``, ``bonus``, ...)."""
    from .evaluate import make_env

    out = {}
    for name in policies:
        e = make_env(env, episodes, "ours", seed, **env_options)
        out[name] = discounted_values(e, ScriptedPolicy(e, name), discounts)
    return out


def _parse_discount(text: str) -> tuple[float, str]:
    g, _, clock = text.partition(":")
    try:
        return float(g), clock or DEFAULT_DISCOUNT[1]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected GAMMA[:per_decision|per_step]") from None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m laqbl_rl.objective", description=__doc__.split("\n")[0])
    p.add_argument("--discounts", nargs="+", type=_parse_discount, default=[DEFAULT_DISCOUNT],
                   help="GAMMA:CLOCK pairs (clock per_decision or per_step)")
    p.add_argument("--p-expert", type=float, default=0.5)
    p.add_argument("--query-failure-prob", type=float, default=0.0)
    p.add_argument("--bonus", type=float, default=0.4)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=4242)
    p.add_argument("--task-sampler", default="grid",
                   help="tasks (ltl.samplers.make_sampler): grid (the space; default), fig5, grid_subset_<n>, "
                        "grid_subset_<n>@<k> (the k-th of those n alone: the objective of one task)")
    p.add_argument("--map-seed", type=int, default=None,
                   help="one map (that of this training seed) for every episode (default: a map per episode)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        table = objective_table(args.discounts, args.episodes, args.seed, p_expert=args.p_expert,
                                query_failure_prob=args.query_failure_prob, bonus=args.bonus,
                                task_sampler=args.task_sampler, map_seed=args.map_seed)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({name: {("return" if k == "return" else f"{k[0]}:{k[1]}"): v for k, v in row.items()}
                          for name, row in table.items()}))
        return 0
    cols = [tuple(d) for d in args.discounts]
    print(f"p_expert {args.p_expert}, {args.episodes} episodes (seed {args.seed}), tasks {args.task_sampler}, "
          f"{'a map per episode' if args.map_seed is None else f'map of seed {args.map_seed}'}: discounted value "
          "from the start")
    print("| policy | undiscounted | " + " | ".join(f"gamma {g} {c}" for g, c in cols) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in cols) + " |")
    for name, row in table.items():
        print(f"| {name} | {row['return']:.3f} | " + " | ".join(f"{row[c]:.3f}" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
