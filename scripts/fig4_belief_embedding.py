"""Paper Fig. 4 (Section V.A): PCA of the action policy's features (CNN(s) and the belief embedding e_b,
concatenated) over rollouts before and after training, coloured by task, intensity by the uncertainty the
detector reports at the ab cell; and the canonical correlation (scikit-learn CCA, 1 component) between the 3
PCA features and that uncertainty, before vs after (the paper reports that it rises with training).

    .venv/bin/python recipes/train_grid.py +experiment=fig4 collector.total_frames=3000000 logger.log_dir=runs/fig4
    .venv/bin/python scripts/fig4_belief_embedding.py --checkpoint runs/fig4/fig4_regular_query_seed0/checkpoint.pt
    .venv/bin/python scripts/fig4_belief_embedding.py --from-results     # redraw from the result files

"Before" is the same architecture as initialised by the trainer (``torch.manual_seed(seed)``), rolled out
with the same episode seed. Rows before the episode's first ab-cell query carry no uncertainty yet (the
belief still holds the task alone): they are drawn faint and left out of the CCA. The uncertainty is the
paper's, the detector's probability p of its reading (0.60..1.00, sign-free: it does not say whether a or b
was favoured); also reported: the CCA with O(a) (p or 1 - p: the belief weight of the a branch), on the PCA
of e_b alone, with the belief entropy, and within each task. Needs the
``figures`` extra (scikit-learn). Writes docs/results/fig4_cca.json, docs/results/fig4_pca_points.csv (a
subsample of the plotted points) and docs/figures/fig4_belief_embedding.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import torch

OUT_JSON, OUT_CSV, OUT_PNG = "docs/results/fig4_cca.json", "docs/results/fig4_pca_points.csv", \
    "docs/figures/fig4_belief_embedding.png"
PHASES = ("before", "after")


def analyse(args) -> tuple[dict, list[dict]]:
    from laqbl_rl.embedding_analysis import cca_correlation, collect_features, pca_cca
    from laqbl_rl.policy_maps import fresh_agent, load_agent
    from laqbl_rl.training.build import make_env_for

    cfg, env, trained, frames = load_agent(args.checkpoint, args.num_envs, args.seed)
    untrained_env = make_env_for(cfg, args.num_envs, args.seed, map_seed=cfg.training_map_seed)
    sampler = untrained_env.transform[-1].task_sampler
    if not hasattr(sampler, "tasks"):
        raise SystemExit(f"{args.checkpoint} was trained on task_sampler={cfg.env.task_sampler!r}; Fig. 4 colours a "
                         "few fixed tasks: pass a checkpoint of +experiment=fig4 (task_sampler fig4)")
    tasks = [str(t.formula) for t in sampler.tasks]
    result = {"checkpoint": args.checkpoint, "frames": frames, "method": cfg.method, "train_seed": cfg.seed,
              "rollout_seed": args.seed, "num_envs": args.num_envs, "env_steps_per_env": args.steps,
              "detector": cfg.env.detector, "task_sampler": cfg.env.task_sampler, "tasks": tasks,
              "uncertainty": "the detector's reported probability at the first ab-cell query of the episode "
                             "(its per-episode confidence p, 0.60..1.00); rows before that query are excluded",
              "features": "pi^a trunk output concat(CNN(s), e_b); PCA with 3 components over all move steps"}
    points, rng = [], np.random.default_rng(0)
    for phase, (e, models) in zip(PHASES, ((untrained_env, fresh_agent(cfg, untrained_env)), (env, trained))):
        torch.manual_seed(args.seed)  # the same action draws in both phases
        d = collect_features(e, models, args.steps)
        obs, conf = d["observed"], d["confidence"]
        full = pca_cca(d["features"], conf, obs)
        eb = pca_cca(d["features"][:, d["state_dim"]:], conf, obs)
        result[phase] = {
            "cca": full["cca"], "cca_vs_reported_a": cca_correlation(full["pcs"][obs], d["reported_a"][obs]),
            "cca_belief_embedding_only": eb["cca"],
            "cca_vs_belief_entropy": cca_correlation(full["pcs"][obs], d["entropy"][obs]),
            "pca_explained_variance": full["explained"], "rows": int(len(obs)), "rows_in_cca": full["n"],
            "rows_per_task": np.bincount(d["task"], minlength=len(tasks)).tolist(),
            "rows_in_cca_per_task": np.bincount(d["task"][obs], minlength=len(tasks)).tolist(),
            # the same CCA within each task (PCA of all rows; tasks with >= 20 rows after an ab query)
            "cca_per_task": {f"phi{t + 1}": cca_correlation(full["pcs"][obs & (d["task"] == t)],
                                                            conf[obs & (d["task"] == t)])
                             for t in range(len(tasks)) if (obs & (d["task"] == t)).sum() >= 20
                             and np.ptp(conf[obs & (d["task"] == t)]) > 0},
        }
        keep = rng.permutation(len(obs))[: args.max_points]
        points += [{"phase": phase, "task": int(d["task"][i]), "confidence": round(float(conf[i]), 2),
                    "observed": int(obs[i]), **{f"pc{j + 1}": round(float(full["pcs"][i, j]), 4) for j in range(3)}}
                   for i in sorted(keep)]
        print(f"{phase}: CCA(PCA-3 of [CNN(s), e_b], p) = {full['cca']:.3f}, with O(a) "
              f"{result[phase]['cca_vs_reported_a']:.3f}, over {full['n']} rows; e_b alone (p) {eb['cca']:.3f}",
              flush=True)
    return result, points


def plot(result: dict, points: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = plt.get_cmap("tab10").colors
    fig = plt.figure(figsize=(13, 6.4))
    for k, phase in enumerate(PHASES):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        rows = [p for p in points if p["phase"] == phase]
        for faint in (True, False):
            sel = [p for p in rows if bool(p["observed"]) != faint]
            if not sel:
                continue
            xyz = np.array([[p["pc1"], p["pc2"], p["pc3"]] for p in sel])
            s = np.array([0.25 + 0.75 * (p["confidence"] - 0.6) / 0.4 for p in sel]).clip(0.1, 1.0)[:, None]
            rgb = 1.0 - s * (1.0 - np.array([base[p["task"] % 10] for p in sel]))  # white -> task colour
            ax.scatter(*xyz.T, c=rgb, s=4 if faint else 10, alpha=0.25 if faint else 0.9, linewidths=0)
        r = result[phase]
        when = "before training" if phase == "before" else f"after {result['frames']:,} frames"
        ax.set_title(f"{when}\nCCA(PCA features, p) = {r['cca']:.3f}, CCA(PCA features, O(a)) = "
                     f"{r['cca_vs_reported_a']:.3f}\n(n = {r['rows_in_cca']} steps after an ab query)", fontsize=10)
        ax.set_xlabel("PC1"), ax.set_ylabel("PC2"), ax.set_zlabel("PC3")
    handles = [plt.Line2D([], [], marker="o", ls="", color=base[i % 10], label=f"$\\varphi_{i + 1}$: {t}")
               for i, t in enumerate(result["tasks"])]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle("Belief-LTL embedding (paper Fig. 4): colour = task, intensity = detector probability at ab "
                 "(0.6 light .. 1.0 dark); faint = before the first ab query", fontsize=10)
    fig.subplots_adjust(bottom=0.2, top=0.86, wspace=0.05)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", help="a checkpoint of +experiment=fig4 (or any run on fixed tasks)")
    p.add_argument("--from-results", action="store_true", help="redraw the figure from --json and --points")
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=400, help="env steps per env, per phase (before / after)")
    p.add_argument("--seed", type=int, default=1000, help="episode seed of the rollouts (not a training seed)")
    p.add_argument("--max-points", type=int, default=3000, help="points per phase kept in --points and the plot")
    p.add_argument("--json", default=OUT_JSON)
    p.add_argument("--points", default=OUT_CSV)
    p.add_argument("--png", default=OUT_PNG)
    args = p.parse_args(argv)
    if args.from_results:
        result = json.loads(Path(args.json).read_text())
        with open(args.points) as f:
            points = [{k: (v if k == "phase" else float(v) if "." in v else int(v)) for k, v in row.items()}
                      for row in csv.DictReader(f)]
    elif not args.checkpoint:
        p.error("give --checkpoint CKPT (a run of recipes/experiment/fig4.yaml), or --from-results to redraw")
    else:
        torch.set_num_threads(1)
        result, points = analyse(args)
        result["command"] = "python scripts/fig4_belief_embedding.py " + " ".join(sys.argv[1:] if argv is None
                                                                                  else argv)
        for path in (args.json, args.points):
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
        with open(args.points, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(points[0]))
            w.writeheader(), w.writerows(points)
        print(f"wrote {args.json}, {args.points}")
    plot(result, points, args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
