"""Collect the ladder runs of ``scripts/ladder_seeds.sh`` (``runs/ladder_<tag>/ladder<rung>_<method>_seed<s>``)
into one result file and a markdown table: per run the evaluation (1000 episodes, test seed 10000) and the
behaviour it converged to.

    .venv/bin/python scripts/collect_ladder.py [--runs runs] [--out docs/results/ladder1_seeds.jsonl]

It prints the table per lever, then the behaviour of each run by map (the run's ``env.map_seed`` from its
``config.json``, else the ``map_seed`` its evaluation recorded, else its seed; several seeds on one map show as
one letter each, in seed order). ``scripts/pair_ladder.py`` pairs two levers' rows by map and replicate.
Behaviour: ``reactive`` when the reaction accuracy (RCT) is >= 0.75; else ``avoid`` when the agent rarely
passes the ab cell (reactivity < 0.2) and ``through`` when it nearly always does (> 0.8); else ``mixed``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import defaultdict
from pathlib import Path

KEYS = ("return_mean", "reactivity_accuracy", "reactivity", "success_rate", "discounted_return_mean",
        "expert/through_after_ab", "beginner/switched_after_ab", "end/wrong_branch")
GUIDED_KEYS = ("guided_switch_prob", "guided_switch_mode", "guided_switch_leave_moves", "guided_switch_route",
               "guided_switch_after", "guided_switch_leave_from", "guided_approach_prob",
               "guided_approach_leave_moves")
NAME = re.compile(r"ladder_?(?P<tag>[^/]*)/ladder(?P<rung>[123])_(?P<method>[a-z0-9_]+)_seed(?P<seed>\d+)\.eval\.json$")


def behaviour(row: dict) -> str:
    if row["reactivity_accuracy"] >= 0.75:
        return "reactive"
    if row["reactivity"] < 0.2:
        return "avoid"
    return "through" if row["reactivity"] > 0.8 else "mixed"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=Path, default=Path("runs"))
    p.add_argument("--out", type=Path, default=Path("docs/results/ladder1_seeds.jsonl"))
    args = p.parse_args(argv)
    rows = []
    for path in sorted(args.runs.glob("ladder*/ladder[123]_*_seed*.eval.json")):
        m = NAME.search(path.as_posix())
        if m is None:
            continue
        try:
            ev = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            print(f"skipping {path}: not a complete evaluation JSON ({e}); still being written?", file=sys.stderr)
            continue
        ckpt = path.with_name(path.name.replace(".eval.json", "")) / "config.json"
        cfg = json.loads(ckpt.read_text()) if ckpt.is_file() else {}
        # the training map: the config's env.map_seed, else the one the evaluation recorded (a copy of a run's
        # evaluation without its config.json), else the run's own seed's map
        map_seed = cfg.get("env", {}).get("map_seed", ev.get("map_seed"))
        row = {"rung": int(m["rung"]), "lever": m["tag"] or "default", "method": m["method"], "seed": int(m["seed"]),
               "map": int(m["seed"]) if map_seed is None else int(map_seed),
               "normalize_advantage": cfg.get("loss", {}).get("normalize_advantage"),
               "entropy_coeff": cfg.get("loss", {}).get("entropy_coeff"), "lr": cfg.get("optim", {}).get("lr"),
               "num_envs": cfg.get("env", {}).get("num_envs"), "random_start": cfg.get("env", {}).get("random_start"),
               "agent_centric": cfg.get("env", {}).get("agent_centric", False),
               "bonus": cfg.get("env", {}).get("bonus"), "bonus_start": cfg.get("env", {}).get("bonus_start"),
               "bonus_anneal_frames": cfg.get("env", {}).get("bonus_anneal_frames"),
               "bonus_gate": cfg.get("env", {}).get("bonus_gate"),
               "query_normalize_advantage": cfg.get("loss", {}).get("query_normalize_advantage"),
               "top_branch_feature": cfg.get("model", {}).get("top_branch_feature"),
               # the guided walks (training.guided; absent from older runs' configs: None)
               **{k: cfg.get("collector", {}).get(k) for k in GUIDED_KEYS},
               # the evaluated checkpoint's frames (evaluations before that key: the run's budget)
               "frames": ev.get("checkpoint_frames", cfg.get("collector", {}).get("total_frames")),
               **{k: ev.get(k) for k in KEYS}}
        row["behaviour"] = behaviour(row)
        rows.append(row)
    if not rows:
        print(f"no ladder evaluations under {args.runs}/ladder*/", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    groups = defaultdict(list)
    for r in rows:
        groups[(r["rung"], r["lever"], r["method"])].append(r)
    print("| rung | lever | method | seeds | reactive / avoid / through / mixed | RT per seed | RCT per seed |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for (rung, lever, method), rs in sorted(groups.items()):
        rs.sort(key=lambda r: r["seed"])
        n = {b: sum(r["behaviour"] == b for r in rs) for b in ("reactive", "avoid", "through", "mixed")}
        print(f"| {rung} | {lever} | {method} | {', '.join(str(r['seed']) for r in rs)} | "
              f"{n['reactive']} / {n['avoid']} / {n['through']} / {n['mixed']} | "
              + ", ".join(f"{r['return_mean']:.2f}" for r in rs) + " | "
              + ", ".join(f"{100 * r['reactivity_accuracy']:.0f}%" for r in rs) + " |")
    # the same runs by map: R reactive, A avoid, T through, M mixed (one letter per seed, in seed order)
    maps = sorted({r["map"] for r in rows})
    print("\n| rung | lever | method | " + " | ".join(f"map {s}" for s in maps) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in maps) + " |")
    for (rung, lever, method), rs in sorted(groups.items()):
        by_map = defaultdict(str)
        for r in rs:  # sorted by seed above
            by_map[r["map"]] += r["behaviour"][0].upper()
        print(f"| {rung} | {lever} | {method} | " + " | ".join(by_map.get(s, "") for s in maps) + " |")
    print(f"wrote {args.out} ({len(rows)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
