"""Reactivity per detector kind from a study's run files (issue #8's evidence table): for each (setting,
depth, method), how often the agent reads the detector at the ab cell and what it does after, separately for
the Expert and the Beginner test episodes, with Welch t-tests against ours and issue #8's targets.

Per (setting, depth, method), over the seeds with an eval row at that depth (each seed's value is its mean
over its test episodes; std over seeds with ddof = 1, undefined with one seed):

========================  ==============================================================================
row key                   meaning (eval row key of ``laqbl_rl.paper_eval.eval_run``)
========================  ==============================================================================
``rt_*``                  return (``return_mean``); ``expert_rt_*`` / ``beginner_rt_*``: of the Expert /
                          Beginner test episodes (``expert/return_mean``, ``beginner/return_mean``)
``rct_*``                 RCT %, the paper's reaction accuracy (``reactivity_accuracy``); with as many Expert
                          as Beginner test episodes, the mean of the two next rows
``expert_correct_*``      % of the Expert episodes that ended through the uncertain disjunct
                          (``expert/reactivity_accuracy``, RCT's Expert half)
``beginner_correct_*``    % of the Beginner episodes that ended by completing the other disjunct
                          (``beginner/reactivity_accuracy``, RCT's Beginner half)
``reactivity_*``          the paper's Fig. 3(c) reactivity: share of episodes through the uncertain
                          disjunct (``reactivity``; 0.5 for the reactive behaviour at p_expert 0.5)
``expert_wrong_*``        % of Expert episodes ended by completing a believed branch the truth did not take
                          (``expert/wrong_branch``)
``success_*``             % of episodes whose task the truth completed (``success_rate``)
``<metric>_mean/_std``    mean and std over seeds; ``<metric>_seeds``: the per-seed values, seed order
``p_rct``/``mark_rct``    Welch's t-test of the method's per-seed RCT against ours (``None``/``"n/a"``: fewer
                          than 2 seeds on a side; ``""`` for ours)
``target``                issue #8's target for the row, or ``""``
========================  ==============================================================================
"""

from __future__ import annotations

from ..methods import METHODS
from .results import DEPTHS, Results
from .table import REFERENCE, _mean_std, mark, welch_p

__all__ = ["ISSUE8_TARGETS", "REACTIVITY_METRICS", "reactivity_markdown", "reactivity_table"]

#: column -> (eval row key, scale), in the markdown's order.
REACTIVITY_METRICS: dict[str, tuple[str, float]] = {
    "rt": ("return_mean", 1.0),
    "expert_rt": ("expert/return_mean", 1.0),
    "beginner_rt": ("beginner/return_mean", 1.0),
    "rct": ("reactivity_accuracy", 100.0),
    "expert_correct": ("expert/reactivity_accuracy", 100.0),
    "beginner_correct": ("beginner/reactivity_accuracy", 100.0),
    "reactivity": ("reactivity", 1.0),
    "expert_wrong": ("expert/wrong_branch", 100.0),
    "success": ("success_rate", 100.0),
}

#: issue #8's targets (its section 6), per (setting, depth, method).
ISSUE8_TARGETS: dict[tuple[str, str, str], str] = {
    ("fig3b", "2-4", "ours"): "reactivity 0.4-0.6, RCT >= 90%",
    ("fig3b", "2-4", "ltl2action"): "RCT about 50%",
    ("table1", "2-4", "ours"): "RT >= 1.10, RCT >= 90%",
    ("table1", "5", "ours"): "RCT >= 80%",
    ("table1", "2-4", "ltl2action"): "RT about 1.0, RCT about 50%",
}


def _seed_values(rows: list[dict], metric: str) -> list[float | None]:
    key, scale = REACTIVITY_METRICS[metric]
    return [None if row.get(key) is None else row[key] * scale for row in rows]


def reactivity_table(results: Results, settings: tuple[str, ...] = ("fig3b", "table1"),
                     methods: tuple[str, ...] | None = None,
                     targets: dict[tuple[str, str, str], str] | None = None) -> list[dict]:
    """One row per (setting, depth, method) that has runs, settings in the given order, depths
    :data:`~laqbl_rl.report.results.DEPTHS`, methods in the paper's order (``methods``: a subset); keys in the
    module docstring. ``targets``: each row's ``target`` by (setting, depth, method); default
    :data:`ISSUE8_TARGETS` (the grid's; pass ``{}`` for another env's study)."""
    targets = ISSUE8_TARGETS if targets is None else targets
    wanted = METHODS if methods is None else tuple(m for m in METHODS if m in methods)
    out = []
    for setting in settings:
        for depth in DEPTHS:
            runs = {m: results.runs_at(setting, m, depth) for m in wanted}
            evals = {m: [run["eval"][depth] for run in rs] for m, rs in runs.items()}
            for method in wanted:
                if not runs[method]:
                    continue
                frames = [r["frames"] for r in runs[method]]
                walls = [r.get("wall_s") for r in runs[method]]
                row: dict = {"setting": setting, "depth": depth, "method": method, "seeds": len(frames),
                             "seed_ids": [r["seed"] for r in runs[method]],
                             "frames_min": min(frames), "frames_max": max(frames),
                             "wall_s_mean": (sum(walls) / len(walls)
                                             if all(isinstance(w, int | float) for w in walls) else None)}
                for metric in REACTIVITY_METRICS:
                    seeds = _seed_values(evals[method], metric)
                    row[f"{metric}_seeds"] = seeds
                    row[f"{metric}_mean"], row[f"{metric}_std"] = _mean_std([v for v in seeds if v is not None])
                if method == REFERENCE or REFERENCE not in evals:
                    row["p_rct"], row["mark_rct"] = None, "" if method == REFERENCE else "n/a"
                else:
                    ours = [v for v in _seed_values(evals[REFERENCE], "rct") if v is not None]
                    p = welch_p([v for v in row["rct_seeds"] if v is not None], ours)
                    row["p_rct"], row["mark_rct"] = p, mark(p)
                row["target"] = targets.get((setting, depth, method), "")
                out.append(row)
    return out


def _ms(row: dict, metric: str, digits: int) -> str:
    mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
    if mean is None:
        return "n.a."
    return f"{mean:.{digits}f}" if std is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def reactivity_markdown(rows: list[dict]) -> str:
    """The rows as a markdown table with its legend; the target column only when a row has a target."""
    with_targets = any(r["target"] for r in rows)
    head = ("| setting | depth | method | seeds | frames | wall per run | RT | RT Expert / Beginner | RCT % "
            "| RCT % per seed "
            "| Expert: through % | Beginner: round % | reactivity | Expert wrong-branch ends % | success % |"
            + (" issue 8 target |" if with_targets else ""))
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    for r in rows:
        frames = (f"{r['frames_min']:,}" if r["frames_min"] == r["frames_max"]
                  else f"{r['frames_min']:,}-{r['frames_max']:,}")
        wall = "—" if r["wall_s_mean"] is None else f"{r['wall_s_mean'] / 60:.0f} min"
        per_seed = ", ".join("—" if v is None else f"{v:.1f}" for v in r["rct_seeds"])
        rct = _ms(r, "rct", 1) + ("" if r["mark_rct"] in ("", "n/a") else r["mark_rct"])
        split = f"{_ms(r, 'expert_rt', 2)} / {_ms(r, 'beginner_rt', 2)}"
        cells = [r["setting"], r["depth"], r["method"], str(r["seeds"]), frames, wall, _ms(r, "rt", 2), split, rct,
                 per_seed, _ms(r, "expert_correct", 1), _ms(r, "beginner_correct", 1), _ms(r, "reactivity", 2),
                 _ms(r, "expert_wrong", 1), _ms(r, "success", 1)] + ([r["target"] or "—"] if with_targets else [])
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Mean ± std over seeds (ddof 1) of each seed's mean over its test episodes (half with an Expert, half "
        "with a Beginner detector). RCT, the paper's reaction accuracy, is the mean of the two next columns: "
        "an Expert episode reacts correctly when it ends through the uncertain disjunct (Expert: through), a "
        "Beginner episode when it ends by completing the other disjunct (Beginner: round); timeouts and "
        "query failures count as incorrect. Reactivity: the share of all episodes that went through (the paper's Fig. "
        "3(c); 0.5 for the reactive behaviour). Marks on RCT: Welch's t-test of the method against ours over "
        "seeds († p < .05, * p < .005, ** p < .0005). Wall: training time per run (mean).",
    ]
    return "\n".join(lines) + "\n"
