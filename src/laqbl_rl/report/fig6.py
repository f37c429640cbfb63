"""The paper's Fig. 6 (c) and (d) from a pipe study's result files (issue #12): the return during training
and the reaction accuracy of the trained policies, per method, over seeds.

=======  ======================================================================================
panel    what
=======  ======================================================================================
(c)      ``return_mean`` during training (``curves/<setting>_<method>_seed<s>.csv``): the mean over
         seeds (line), +-1 std over seeds (band; ddof 1), as :func:`~laqbl_rl.report.fig3`
(d)      test reaction accuracy (``runs/*.json``, depth 2-4): per method three bars, RCT and its two
         halves (Expert episodes that ended through the uncertain disjunct, Beginner episodes that ended
         by completing the other one),
         mean over seeds with +-1 std error bars and each seed as a dot; RCT marked by Welch's t-test
         of the method against ours as the paper marks it (* p < .005, ** p < .0005, † p < .05)
=======  ======================================================================================
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import _COLORS, curve_panel, save_figure
from .reactivity import reactivity_markdown, reactivity_table
from .results import Results

__all__ = ["FIG6_BARS", "fig6"]

#: panel (d)'s bars: (row metric, label)
FIG6_BARS = (("rct", "RCT"), ("expert_correct", "Expert: through"), ("beginner_correct", "Beginner: round"))


def fig6(results: Results, out_dir: str | Path, setting: str = "table1", depth: str = "2-4",
         smooth: int = 1) -> tuple[Path, str]:
    """Draw Fig. 6 (c)-(d) into ``out_dir/fig6.png`` and write ``out_dir/fig6.md`` (the figure, its caption
    and the :func:`~laqbl_rl.report.reactivity.reactivity_table` of ``setting``). Returns the PNG's path and
    the caption. Raises ``ValueError`` when ``setting`` has no run at ``depth``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if smooth < 1:
        raise ValueError(f"smooth must be >= 1 (a window of logged updates), got {smooth}")
    table = reactivity_table(results, settings=(setting,), targets={})  # issue #8's targets are the grid's
    rows = [r for r in table if r["depth"] == depth]
    if not rows:
        raise ValueError(f"no run of setting {setting!r} evaluated at depth {depth!r} in {results.root}; "
                         f"settings there: {results.settings()}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, (ax_c, ax_d) = plt.subplots(1, 2, figsize=(12, 4.4))
    notes = curve_panel(ax_c, results.curves, setting, "return_mean", smooth,
                        f"(c) return during training ({setting})", "return")

    width = 0.8 / len(rows)
    for i, row in enumerate(rows):
        xs = np.arange(len(FIG6_BARS)) + (i - (len(rows) - 1) / 2) * width
        means = [row[f"{m}_mean"] or 0.0 for m, _ in FIG6_BARS]
        stds = [row[f"{m}_std"] or 0.0 for m, _ in FIG6_BARS]
        color = _COLORS[row["method"]]
        ax_d.bar(xs, means, width * 0.9, yerr=stds, color=color, alpha=0.6, capsize=3,
                 label=f"{row['method']} ({row['seeds']} seeds)")
        for x, (m, _) in zip(xs, FIG6_BARS):
            seeds = [v for v in row[f"{m}_seeds"] if v is not None]
            ax_d.scatter([x] * len(seeds), seeds, color=color, edgecolor="black", s=14, zorder=3)
        if row["mark_rct"] not in ("", "n/a"):
            ax_d.text(xs[0], means[0] + stds[0] + 2, row["mark_rct"], ha="center", fontsize=11)
    ax_d.set_xticks(np.arange(len(FIG6_BARS)), [label for _, label in FIG6_BARS])
    ax_d.set_ylim(0, 105)
    ax_d.set_ylabel("%")
    ax_d.set_title(f"(d) reaction accuracy, test (depth {depth})")
    ax_d.grid(alpha=0.3, axis="y")
    ax_d.legend(fontsize=8)
    caption = (f"Fig. 6 (c)-(d) from the result files of setting {setting}. (c): mean over seeds, band +-1 std "
               "over seeds (ddof 1); "
               + (f"each seed smoothed over {smooth} logged updates" if smooth > 1 else "no smoothing")
               + ". (d): bars are means over seeds, error bars +-1 std, dots the seeds; RCT marked by Welch's "
               "t-test against ours (* p < .005, ** p < .0005, † p < .05; no mark: p >= .05)."
               + (" " + "; ".join(notes) + "." if notes else ""))
    return save_figure(fig, out_dir, "fig6", "Fig. 6", caption, bottom=0.08, extra=reactivity_markdown(table)), caption
