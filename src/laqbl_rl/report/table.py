"""The paper's Table I from a study's run files: the 4 methods x depth (2-4, 5) of the ``table1`` setting,
Welch t-tests of each baseline against ours over seeds, the paper's numbers beside ours.

Per (depth, method), over the seeds that have an eval row at that depth (each seed's value is its mean over
its 1000 test episodes; std over seeds with ddof = 1, undefined with one seed):

====================  =================================================================================
row key               meaning
====================  =================================================================================
``rt_mean/_std``      RT: mean +- std over seeds of the per-seed mean return
``rt_episode_std``    the std of the return over all episodes of all seeds (pooled from the per-seed
                      means and stds); the paper's +- is of this size (returns lie in {0, 1, 1.4})
``rct_mean/_std``     RCT (%): the per-seed ``reactivity_accuracy``
``nes_mean/_std``     NEs: the per-seed ``empty_cell_visits_mean``
``qfr_mean/_std``     QFR (%), the paper's: per seed query failures / queries on empty cells (``qfr``);
                      mean over the seeds where it is defined (``qfr_seeds``); ``None`` (n.a.) when no
                      seed made a query on an empty cell
``qfr_pooled``        QFR (%) over all queries on empty cells of all seeds (summed failures / summed
                      queries; the paper "averaged over queries"), when the rows carry the counts
                      ``empty_queries`` / ``empty_query_failures``; the markdown shows it when present,
                      else ``qfr_mean +- qfr_std``
``failed_mean/_std``  the share (%) of episodes ended by a query failure (``query_failure_rate``)
``p_<m>``/``mark_<m>`` for m in rt, rct, nes and each baseline: Welch's t-test
                      (``scipy.stats.ttest_ind(baseline, ours, equal_var=False)``) over seeds; marks as
                      the paper: ``**`` p < .0005, ``*`` p < .005, ``†`` p < .05; ``None`` / ``"n/a"`` with
                      fewer than 2 seeds on either side (or no variance on both)
``paper_*``           the paper's published numbers (:data:`PAPER_TABLE1`)
====================  =================================================================================
"""

from __future__ import annotations

import csv
import math
import statistics
from pathlib import Path

from ..methods import METHODS
from .results import DEPTHS, Results

__all__ = ["PAPER_TABLE1", "TABLE1_SETTING", "mark", "table1", "table1_csv", "table1_markdown", "welch_p"]

TABLE1_SETTING = "table1"
REFERENCE = "ours"
TESTED = ("rt", "rct", "nes")  # the metrics tested against ours (the paper marks RT and RCT)

#: The paper's published Table I (these are the paper's figures, not ours): /work/shared/paper/
#: 000_fa9ce54a68fecab0.txt (the LaTeX source), table ``table:test_result``, lines 367-370 (Depth2-4) and
#: 373-376 (Depth5). rt/rt_std: RT mean +- std; rct: RCT (%); nes/nes_std: NEs mean +- std; qfr: QFR (%),
#: None where the paper prints "-"; marks: its t-test marks (``**`` p < .0005, ``*`` p < .005, ``†`` p < .05).
PAPER_TABLE1: dict[str, dict[str, dict]] = {
    "2-4": {
        "ours": dict(rt=1.13, rt_std=0.30, rct=95.1, nes=9.27, nes_std=17.52, qfr=2.6, marks={}),
        "ltl2action": dict(rt=0.99, rt_std=0.51, rct=49.1, nes=6.98, nes_std=9.36, qfr=2.7, marks={"rct": "**"}),
        "regular_query": dict(rt=0.99, rt_std=0.46, rct=64.5, nes=0.67, nes_std=0.93, qfr=None, marks={"rct": "**"}),
        "query_action": dict(rt=1.01, rt_std=0.49, rct=49.6, nes=15.33, nes_std=27.55, qfr=5.6, marks={"rct": "**"}),
    },
    "5": {
        "ours": dict(rt=1.07, rt_std=0.37, rct=86.9, nes=18.04, nes_std=24.09, qfr=3.1, marks={}),
        "ltl2action": dict(rt=0.96, rt_std=0.50, rct=48.3, nes=13.86, nes_std=18.53, qfr=2.5, marks={"rct": "**"}),
        "regular_query": dict(rt=0.91, rt_std=0.53, rct=54.9, nes=1.2, nes_std=1.59, qfr=None,
                              marks={"rt": "†", "rct": "**"}),
        "query_action": dict(rt=0.68, rt_std=0.66, rct=33.1, nes=57.51, nes_std=653.08, qfr=6.3,
                             marks={"rt": "*", "rct": "**"}),
    },
}

# per metric: the eval row's key and its scale in the table
_SOURCES = {"rt": ("return_mean", 1.0), "rct": ("reactivity_accuracy", 100.0), "nes": ("empty_cell_visits_mean", 1.0),
            "qfr": ("qfr", 100.0), "failed": ("query_failure_rate", 100.0)}


def welch_p(a: list[float], b: list[float]) -> float | None:
    """Two-sided p of Welch's t-test of ``a`` vs ``b``; ``None`` with fewer than 2 values on either side or
    when scipy returns NaN (no variance in both)."""
    if len(a) < 2 or len(b) < 2:
        return None
    from scipy.stats import ttest_ind

    p = float(ttest_ind(a, b, equal_var=False).pvalue)
    return None if math.isnan(p) else p


def mark(p: float | None) -> str:
    """The paper's mark of a p-value: ``**`` p < .0005, ``*`` p < .005, ``†`` p < .05, else ``""``;
    ``"n/a"`` when there was no test."""
    if p is None:
        return "n/a"
    return "**" if p < 0.0005 else "*" if p < 0.005 else "†" if p < 0.05 else ""


def _values(rows: list[dict], metric: str) -> list[float]:
    key, scale = _SOURCES[metric]
    return [row[key] * scale for row in rows if row.get(key) is not None]


def _mean_std(xs: list[float]) -> tuple[float | None, float | None]:
    if not xs:
        return None, None
    return statistics.fmean(xs), statistics.stdev(xs) if len(xs) > 1 else None


def table1(results: Results, setting: str = TABLE1_SETTING) -> list[dict]:
    """One row per (depth, method), depths :data:`~laqbl_rl.report.results.DEPTHS`, methods in the paper's
    order; keys in the module docstring. A method without runs at a depth has ``seeds`` 0 and ``None``s."""
    out = []
    for depth in DEPTHS:
        runs = {m: results.runs_at(setting, m, depth) for m in METHODS}
        evals = {m: [run["eval"][depth] for run in rs] for m, rs in runs.items()}
        for method in METHODS:
            rows = evals[method]
            row: dict = {"setting": setting, "depth": depth, "method": method, "seeds": len(rows)}
            frames = [r["frames"] for r in runs[method]]
            row["frames_min"], row["frames_max"] = (min(frames), max(frames)) if frames else (None, None)
            walls = [r.get("wall_s") for r in runs[method]]
            row["wall_s"] = sum(walls) if walls and all(isinstance(w, int | float) for w in walls) else None
            row["machines"] = "; ".join(sorted({str(r.get("machine") or "unknown") for r in runs[method]}))
            for metric in _SOURCES:
                row[f"{metric}_mean"], row[f"{metric}_std"] = _mean_std(_values(rows, metric))
            row["qfr_seeds"] = len(_values(rows, "qfr"))
            row["qfr_pooled"] = _pooled_qfr(rows)
            row["rt_episode_std"] = _pooled_std(rows)
            for metric in TESTED:
                if method == REFERENCE:
                    row[f"p_{metric}"], row[f"mark_{metric}"] = None, ""
                else:
                    p = welch_p(_values(rows, metric), _values(evals[REFERENCE], metric))
                    row[f"p_{metric}"], row[f"mark_{metric}"] = p, mark(p)
            paper = PAPER_TABLE1[depth][method]
            for k in ("rt", "rt_std", "rct", "nes", "nes_std", "qfr"):
                row[f"paper_{k}"] = paper[k]
            for metric in TESTED:
                row[f"paper_mark_{metric}"] = paper["marks"].get(metric, "")
            out.append(row)
    return out


def _pooled_qfr(rows: list[dict]) -> float | None:
    """QFR (%) over all test episodes of the seeds: summed failures / summed empty-cell queries, when every
    row has the counts (``empty_queries``, ``empty_query_failures``); ``None`` otherwise or without queries."""
    counts = [(r.get("empty_queries"), r.get("empty_query_failures")) for r in rows]
    if not rows or not all(isinstance(v, int) and not isinstance(v, bool) for c in counts for v in c):
        return None
    queries = sum(q for q, _ in counts)
    return 100.0 * sum(f for _, f in counts) / queries if queries else None


def _pooled_std(rows: list[dict]) -> float | None:
    """Std of the return over all episodes of the seeds (equal episode counts per seed)."""
    if not rows or any(r.get("return_std") is None for r in rows):
        return None
    m = [r["return_mean"] for r in rows]
    second = statistics.fmean(r["return_std"] ** 2 + r["return_mean"] ** 2 for r in rows)
    return math.sqrt(max(second - statistics.fmean(m) ** 2, 0.0))


def _num(x: float | None, digits: int) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _cell(row: dict, metric: str, digits: int) -> str:
    mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
    if metric == "qfr" and row["qfr_pooled"] is not None:
        mean, std = row["qfr_pooled"], None  # pooled over all queries, as the paper averages
    if mean is None:
        return "n.a." if row["seeds"] else "missing"
    text = _num(mean, digits) if std is None else f"{_num(mean, digits)} ± {_num(std, digits)}"
    if metric == "rt" and row["rt_episode_std"] is not None:
        text += f" [{row['rt_episode_std']:.2f}]"
    m = row.get(f"mark_{metric}", "")
    return text + (f" ({m})" if m == "n/a" else m)


def _paper(row: dict, metric: str, digits: int) -> str:
    value, std = row[f"paper_{metric}"], row.get(f"paper_{metric}_std")
    if value is None:
        return "-"
    text = f"{value:.{digits}f}" + ("" if std is None else f" ± {std:.{digits}f}")
    return text + row.get(f"paper_mark_{metric}", "")


def table1_markdown(rows: list[dict]) -> str:
    """Table I as a markdown table (ours, then the paper's number in the next column), with its legend."""
    head = ("| depth | method | seeds | frames | RT | RT (paper) | RCT % | RCT % (paper) | NEs | NEs (paper) "
            "| QFR % | QFR % (paper) | failed episodes % |")
    lines = [head, "|" + " --- |" * head.count(" | ") + " --- |"]
    for r in rows:
        frames = ("—" if r["frames_min"] is None else f"{r['frames_min']:,}" if r["frames_min"] == r["frames_max"]
                  else f"{r['frames_min']:,}-{r['frames_max']:,}")
        cells = [r["depth"], r["method"], str(r["seeds"]), frames]
        for metric, digits in (("rt", 2), ("rct", 1), ("nes", 2), ("qfr", 1)):
            cells += [_cell(r, metric, digits), _paper(r, metric, digits)]
        lines.append("| " + " | ".join([*cells, _cell(r, "failed", 1)]) + " |")
    walls = [r["wall_s"] for r in rows if r["depth"] == DEPTHS[0] and r["wall_s"] is not None]
    machines = sorted({m for r in rows if r["seeds"] for m in r["machines"].split("; ")})
    lines += [
        "",
        "Ours: mean ± std over seeds (ddof 1) of each seed's mean over its test episodes; RT's [bracket] is the "
        "std over all episodes of all seeds, the size of the paper's ±. Marks: Welch's t-test of the baseline "
        "against ours over seeds (`scipy.stats.ttest_ind(equal_var=False)`), as the paper: † p < .05, "
        "* p < .005, ** p < .0005 (p-values in table1.csv); (n/a): no test, fewer than 2 seeds on a side. "
        "QFR: the paper's query failure rate, query failures / queries on empty cells, pooled over all "
        "queries of all seeds (without ±), or, where the run files lack the counts, the mean ± std of the "
        "seeds' rates (n.a.: no query on an empty cell); failed episodes: the share of episodes ended by a "
        "query failure. missing: no run of that method in the results.",
        "Paper: its Table I (15 seeds, 1000 test episodes per seed), `PAPER_TABLE1` in "
        "`src/laqbl_rl/report/table.py`.",
        f"Training wall time of the {rows[0]['setting']} runs: {sum(walls) / 3600:.1f} h in all; machines: "
        f"{', '.join(machines) or 'unknown'}.",
    ]
    return "\n".join(lines) + "\n"


def table1_csv(rows: list[dict], path: str | Path) -> None:
    """Write the rows (every key, ``None`` as an empty cell) to ``path``."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else v for k, v in r.items()})
