"""The grid study's report from its result files alone (issue #11): Table I with t-tests, Fig. 3.

    python scripts/report_grid.py --from-results docs/results/grid_study

=====================  =========================================================================
module                 what
=====================  =========================================================================
``report.results``     :func:`load_results`: read and check ``runs/*.json`` and ``curves/*.csv``
``report.table``       :func:`table1` rows, :func:`table1_markdown`, :func:`table1_csv`,
                       :data:`PAPER_TABLE1` (the paper's published numbers)
``report.figures``     :func:`fig3`
=====================  =========================================================================

Imports nothing that trains: no env, model or checkpoint is needed (numpy, scipy, matplotlib).
"""

from __future__ import annotations

from pathlib import Path

from .figures import FIG3_PANELS, fig3
from .results import DEPTHS, Results, ResultsError, load_results
from .table import PAPER_TABLE1, mark, table1, table1_csv, table1_markdown, welch_p

__all__ = ["DEPTHS", "FIG3_PANELS", "PAPER_TABLE1", "Results", "ResultsError", "fig3", "load_results", "mark",
           "table1", "table1_csv", "table1_markdown", "welch_p", "write_report"]


def write_report(results_dir: str | Path, figures_dir: str | Path, out_dir: str | Path | None = None,
                 smooth: int = 1) -> dict[str, Path]:
    """Write ``table1.md`` and ``table1.csv`` into ``out_dir`` (default: ``results_dir``) and Fig. 3 into
    ``figures_dir``; returns the paths written. Raises :class:`ResultsError` on a missing or malformed
    results folder (the message names the file)."""
    results = load_results(results_dir)
    out_dir = Path(results_dir if out_dir is None else out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = table1(results)
    md, csv_path = out_dir / "table1.md", out_dir / "table1.csv"
    md.write_text("# Table I (grid study)\n\n" + table1_markdown(rows))
    table1_csv(rows, csv_path)
    png, _ = fig3(results.curves, figures_dir, smooth=smooth)
    return {"table1.md": md, "table1.csv": csv_path, "fig3.png": png, "fig3.md": Path(figures_dir) / "fig3.md"}
