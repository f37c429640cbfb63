"""The paper's Table I evaluation of one trained run (:func:`eval_run`), used by
``scripts/evaluate_paper.py`` and the grid study's sweep (:mod:`laqbl_rl.sweep`).

Per run and depth: ``episodes`` episodes with each fixed detector (Expert only, then Beginner only), on the
training map (``map_seed`` = the run's seed) with episode seeds from ``seed`` (give one distinct from the
training seeds: the paper's test episodes are not the training ones), the other env settings (query
failure, bonus) the checkpoint's own.

The row it returns (one JSON-able dict):

=========================================== =======================================================
key                                         value
=========================================== =======================================================
``run``, ``method``, ``seed``, ``frames``   the run folder, and its checkpoint's method, seed, frames
``depth``, ``query_failure_prob``           the task depth evaluated, the run's query failure rule
``episodes``                                2 x ``episodes`` (both detectors)
``return_mean``, ``return_std``             RT over all episodes (std pooled from the two halves)
``reactivity_accuracy``, ``reactivity``     RCT, and the share of reactive episodes (mean of halves)
``success_rate``, ``empty_cell_visits_mean`` truth completed; NEs (empty-cell visits per episode)
``query_failure_rate``                      episodes ended by a query failure (per episode)
``qfr``                                     the paper's QFR: query failures / queries on empty cells,
                                            pooled over all episodes; ``None`` without such queries
``empty_queries``, ``empty_query_failures`` the counts behind ``qfr`` (``None`` if not reported)
``end/wrong_branch``                        episodes that completed the wrong disjunct
``expert/...``, ``beginner/...``            each half's RT, RCT, reactivity and the ab diagnostics
=========================================== =======================================================
"""

from __future__ import annotations

from pathlib import Path

from .evaluate import evaluate
from .training.checkpoint import load_policy_for_eval

__all__ = ["DETECTORS", "KEYS", "eval_run"]

#: the means over the two halves (Expert, Beginner) that a row holds
KEYS = ("return_mean", "reactivity_accuracy", "reactivity", "success_rate", "empty_cell_visits_mean",
        "query_failure_rate", "end/wrong_branch")
#: the fixed detectors of Table I: name -> p_expert
DETECTORS = (("expert", 1.0), ("beginner", 0.0))


def eval_run(run: str | Path, depth: str, episodes: int, seed: int, num_envs: int = 50) -> dict:
    """Evaluate the checkpoint of run folder ``run`` at ``depth`` ("2-4" or "5") with ``episodes``
    episodes per fixed detector, episode seed ``seed``, ``num_envs`` batched envs; returns the row above."""
    run = Path(run)
    parts = {}
    for name, p_expert in DETECTORS:
        env, policy, info = load_policy_for_eval(run / "checkpoint.pt", None, num_envs, seed, depth=depth,
                                                 p_expert=p_expert)
        parts[name] = evaluate(env, policy, episodes, seed=seed)
        env.close()
        frames, config = info["frames"], info["config"]
    row = {"run": str(run), "method": config["method"], "seed": config["seed"], "frames": frames, "depth": depth,
           "query_failure_prob": config["env"]["query_failure_prob"], "episodes": 2 * episodes}
    for k in KEYS:
        vals = [parts[n].get(k) for n in parts]
        row[k] = sum(vals) / 2 if all(isinstance(v, float) for v in vals) else None
    # RT's std over all episodes from the two halves' means and stds
    m = [parts[n]["return_mean"] for n in parts]
    s = [parts[n]["return_std"] for n in parts]
    row["return_std"] = max(sum(si**2 + mi**2 for si, mi in zip(s, m)) / 2 - row["return_mean"] ** 2, 0.0) ** 0.5
    # QFR pooled over both halves (a ratio of sums, not a mean of the halves' ratios)
    counts = [(parts[n].get("empty_queries"), parts[n].get("empty_query_failures")) for n in parts]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for c in counts for v in c):
        queries, failures = int(sum(q for q, _ in counts)), int(sum(f for _, f in counts))
        row.update(empty_queries=queries, empty_query_failures=failures, qfr=failures / queries if queries else None)
    else:
        row.update(empty_queries=None, empty_query_failures=None, qfr=None)
    for n in parts:
        for k in ("return_mean", "reactivity", "reactivity_accuracy"):
            row[f"{n}/{k}"] = parts[n][k]
        for k in ("queried_ab", "through_after_ab", "switched_after_ab", "wrong_after_through", "wrong_branch"):
            row[f"{n}/{k}"] = parts[n].get(f"{n}/{k}")
    return row
