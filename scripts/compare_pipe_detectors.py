"""How trained pipe policies (and the scripted references) fare with the learned camera detector compared with
the synthetic Expert / Beginner detectors (issue #12, part 3).

    OMP_NUM_THREADS=1 .venv/bin/python scripts/compare_pipe_detectors.py \\
        --checkpoints runs/cnn_compare/table1_ours_seed0/checkpoint.pt \\
                      runs/cnn_compare/table1_ltl2action_seed0/checkpoint.pt \\
        --scripted --episodes 500 --out docs/results/cnn_detector_policies.jsonl

Every policy is evaluated (``laqbl_rl.evaluate.evaluate``, the pipe with ``render=cache``, episode seed
``--seed``, the checkpoint's other settings: table1's query failure 0.1 for the trained ones, the env
defaults for the scripted ones) with each detector setting:

==================  =============================================================================
``expert``          EventDetector, p_expert 1: 0.95 on the true reading with probability 0.95
``beginner``        EventDetector, p_expert 0: always 0.5 / 0.5
``expert_beginner`` EventDetector, p_expert 0.5 (the training setting)
``cnn_good``        the learned detector (``--detector-checkpoint``), good camera conditions
``cnn_poor``        the learned detector, poor camera conditions (dark, noisy, blurred)
``cnn_mixed``       the learned detector, good or poor with probability 0.5 per episode
==================  =============================================================================

Writes one JSON object per (policy, detector) to ``--out`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

SETTINGS = {
    "expert": {"detector": "expert_beginner", "p_expert": 1.0},
    "beginner": {"detector": "expert_beginner", "p_expert": 0.0},
    "expert_beginner": {"detector": "expert_beginner", "p_expert": 0.5},
    "cnn_good": {"detector": "cnn", "p_expert": 1.0},
    "cnn_poor": {"detector": "cnn", "p_expert": 0.0},
    "cnn_mixed": {"detector": "cnn", "p_expert": 0.5},
}
COLUMNS = ("return_mean", "success_rate", "reactivity", "queries_mean", "query_failure_rate", "end/wrong_branch")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkpoints", nargs="*", default=[])
    p.add_argument("--scripted", action="store_true", help="also the scripted through / avoid / reactive policies")
    p.add_argument("--detector-checkpoint", default="docs/checkpoints/cnn_detector.pt")
    p.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=list(SETTINGS))
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--num-envs", type=int, default=50)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--out", default="docs/results/cnn_detector_policies.jsonl")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    from laqbl_rl.envs import make_pipe_env
    from laqbl_rl.evaluate import evaluate
    from laqbl_rl.policies.scripted import ScriptedPolicy
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    policies = [("checkpoint", c) for c in args.checkpoints]
    if args.scripted:
        policies += [("scripted", b) for b in ("through", "avoid", "reactive")]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with out.open("w") as f:
        for kind, what in policies:
            for name in args.settings:
                opts = {**SETTINGS[name], "render": "cache"}
                if opts["detector"] == "cnn":
                    opts["detector_checkpoint"] = args.detector_checkpoint
                if kind == "checkpoint":
                    env, policy, info = load_policy_for_eval(what, "pipe", args.num_envs, args.seed, None, **opts)
                    label, method = what, info["method"]
                else:
                    env = make_pipe_env(args.num_envs, "ours", args.seed, **opts)
                    policy, label, method = ScriptedPolicy(env, what), f"scripted:{what}", "ours"
                summary = evaluate(env, policy, args.episodes, seed=args.seed)
                env.close()
                row = {"policy": label, "method": method, "detector_setting": name, **opts, "seed": args.seed,
                       "episodes": args.episodes, **summary}
                f.write(json.dumps(row) + "\n")
                f.flush()
                rows.append(row)
                print(f"{label:<60} {name:<16} " + "  ".join(f"{c} {row.get(c, float('nan')):.3f}" for c in COLUMNS),
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
