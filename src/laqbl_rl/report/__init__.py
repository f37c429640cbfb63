"""The grid study's report from its result files alone (issue #11): Table I with t-tests, Fig. 3.

    python scripts/report_grid.py --from-results docs/results/grid_study

=====================  =========================================================================
module                 what
=====================  =========================================================================
``report.results``     :func:`load_results`: read and check ``runs/*.json`` and ``curves/*.csv``
``report.table``       :func:`table1` rows, :func:`table1_markdown`, :func:`table1_csv`,
                       :data:`PAPER_TABLE1` (the paper's published numbers)
``report.figures``     :func:`fig3`
``report.reactivity``  :func:`reactivity_table` / :func:`reactivity_markdown`: what the agent does after
                       the ab reading, per detector kind, against issue #8's targets
``report.fig6``        :func:`fig6`: the pipe study's Fig. 6 (c)-(d) (``scripts/report_pipe.py``)
=====================  =========================================================================

Imports nothing that trains: no env, model or checkpoint is needed (numpy, scipy, matplotlib).
"""

from __future__ import annotations

from pathlib import Path

from .fig6 import FIG6_BARS, fig6
from .figures import FIG3_PANELS, fig3
from .reactivity import ISSUE8_TARGETS, REACTIVITY_METRICS, reactivity_markdown, reactivity_table
from .results import DEPTHS, Results, ResultsError, load_results
from .table import PAPER_TABLE1, mark, table1, table1_csv, table1_markdown, welch_p

__all__ = ["DEPTHS", "FIG3_PANELS", "FIG6_BARS", "ISSUE8_TARGETS", "PAPER_TABLE1", "REACTIVITY_METRICS", "Results",
           "ResultsError", "fig3", "fig6", "load_results", "mark", "reactivity_markdown", "reactivity_table", "table1",
           "table1_csv", "table1_markdown", "welch_p", "write_report"]


def write_report(results_dir: str | Path, figures_dir: str | Path, out_dir: str | Path | None = None,
                 smooth: int = 1) -> dict[str, Path]:
    """Write ``table1.md``, ``table1.csv`` and ``reactivity.md`` (the ``fig3b`` and ``table1`` settings,
    :func:`reactivity_table`) into ``out_dir`` (default: ``results_dir``) and Fig. 3 into
    ``figures_dir``; returns the paths written. Raises :class:`ResultsError` on a missing or malformed
    results folder (the message names the file)."""
    results = load_results(results_dir)
    out_dir = Path(results_dir if out_dir is None else out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = table1(results)
    md, csv_path = out_dir / "table1.md", out_dir / "table1.csv"
    md.write_text("# Table I (grid study)\n\n" + table1_markdown(rows))
    table1_csv(rows, csv_path)
    reactivity = out_dir / "reactivity.md"
    reactivity.write_text("# What the agent does after the ab reading (grid study)\n\n"
                          + reactivity_markdown(reactivity_table(results, settings=("fig3b", "table1"))))
    png, _ = fig3(results.curves, figures_dir, smooth=smooth)
    return {"table1.md": md, "table1.csv": csv_path, "reactivity.md": reactivity, "fig3.png": png,
            "fig3.md": Path(figures_dir) / "fig3.md"}
