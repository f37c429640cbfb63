"""The paper's Fig. 3 from a study's training curves (``curves/<setting>_<method>_seed<s>.csv``).

=======  ==========  ======================  ==============================================================
panel    setting     column                  what
=======  ==========  ======================  ==============================================================
(a)      ``fig3a``   ``return_mean``         return during training, p_expert 0.95, no query failure
(b)      ``fig3b``   ``return_mean``         return during training, p_expert 0.5, no query failure
(c)      ``fig3b``   ``train/reactivity``    reactivity during (b): share of episodes ended through the
                                             uncertain disjunct
(d)      ``table1``  ``return_mean``         the 4 methods with query failure 0.1
=======  ==========  ======================  ==============================================================

One line per method: the mean over seeds; the band is +-1 std over seeds (ddof 1; no band with one
seed); x axis in frames (the curves' ``frames`` column). Seeds of a method are logged at the same frame
counts: a method whose seeds have unequal lengths is truncated to its shortest seed, and the caption says so;
different frames at the same row are an error. Each seed's curve can be smoothed first (a trailing moving
average over ``smooth`` logged updates, NaN-aware); the caption states the window.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..methods import METHODS
from .results import ResultsError

__all__ = ["FIG3_PANELS", "fig3"]

#: (label, setting, column, y label)
FIG3_PANELS = (
    ("(a) p_expert 0.95", "fig3a", "return_mean", "return"),
    ("(b) p_expert 0.5", "fig3b", "return_mean", "return"),
    ("(c) reactivity during (b)", "fig3b", "train/reactivity", "reactivity"),
    ("(d) query failure 0.1 (table1)", "table1", "return_mean", "return"),
)
_COLORS = dict(zip(METHODS, ("tab:red", "tab:blue", "tab:green", "tab:orange")))


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return y
    out = np.empty_like(y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a window of NaNs stays NaN
        for i in range(len(y)):
            out[i] = np.nanmean(y[max(0, i - k + 1): i + 1])
    return out


def _stack(curves: dict, setting: str, method: str, column: str, smooth: int):
    """(frames [T], values [S, T], seeds, truncation note or None) of one method, or None without curves."""
    seeds = sorted(s for (st, m, s) in curves if st == setting and m == method)
    if not seeds:
        return None
    runs = [curves[(setting, method, s)] for s in seeds]
    for s, c in zip(seeds, runs):
        if column not in c:
            raise ResultsError(f"curves/{setting}_{method}_seed{s}.csv: no column {column!r} (columns: "
                               f"{', '.join(c)})")
    lengths = [len(c["frames"]) for c in runs]
    t = min(lengths)
    frames = runs[0]["frames"][:t]
    for s, c in zip(seeds, runs):
        if not np.array_equal(c["frames"][:t], frames):
            raise ResultsError(f"curves/{setting}_{method}_seed{s}.csv: logged at other frame counts than "
                               f"seed {seeds[0]}: the seeds of a method must share their frames column")
    note = None if len(set(lengths)) == 1 else (f"{setting}/{method} truncated to {t} rows (its seeds have "
                                                 f"{min(lengths)}-{max(lengths)})")
    values = np.stack([_smooth(c[column][:t], smooth) for c in runs])
    return frames, values, seeds, note


def curve_panel(ax, curves: dict, setting: str, column: str, smooth: int, title: str, ylabel: str) -> list[str]:
    """Draw one panel: per method of ``setting`` the mean over seeds of ``column`` (line) and +-1 std over
    seeds (band, ddof 1; none with one seed), x in frames; a panel without curves says so. Returns the
    truncation notes of :func:`_stack` (for the caption)."""
    from matplotlib.ticker import EngFormatter

    notes = []
    for method in METHODS:
        got = _stack(curves, setting, method, column, smooth)
        if got is None:
            continue
        frames, values, seeds, note = got
        notes += [note] if note else []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (a scalar not logged yet)
            mean = np.nanmean(values, axis=0)
            std = np.nanstd(values, axis=0, ddof=1) if len(seeds) > 1 else None
        ax.plot(frames, mean, color=_COLORS[method], label=f"{method} ({len(seeds)} seeds)")
        if std is not None:
            ax.fill_between(frames, mean - std, mean + std, color=_COLORS[method], alpha=0.2, linewidth=0)
    if not ax.lines:
        ax.text(0.5, 0.5, f"no curves of setting {setting}", ha="center", va="center", transform=ax.transAxes)
        ax.set_xticks([])  # no frame axis to show (EngFormatter would label 0..1 as milli-frames)
    else:
        ax.legend(fontsize=8)
    ax.set_title(title)
    ax.set_xlabel("frames")
    ax.xaxis.set_major_formatter(EngFormatter())  # 20k, 1M
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return notes


def save_figure(fig, out_dir: Path, name: str, title: str, caption: str, bottom: float, extra: str = "") -> Path:
    """Put ``caption`` under ``fig``, save it as ``out_dir/<name>.png`` and write ``out_dir/<name>.md`` (the
    image, the caption, then ``extra``); closes the figure and returns the PNG's path."""
    import matplotlib.pyplot as plt

    fig.text(0.01, 0.01, caption, fontsize=8, wrap=True)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    path = out_dir / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    (out_dir / f"{name}.md").write_text(f"![{title}]({name}.png)\n\n{caption}\n" + (f"\n{extra}" if extra else ""))
    return path


def fig3(curves: dict, out_dir: str | Path, smooth: int = 1) -> tuple[Path, str]:
    """Draw Fig. 3 into ``out_dir/fig3.png`` (and its caption into ``out_dir/fig3.md``).

    Args:
        curves: ``{(setting, method, seed): {column: float64 array [T]}}``
            (:attr:`~laqbl_rl.report.results.Results.curves`).
        out_dir: created if needed.
        smooth: trailing moving-average window over logged updates, per seed (1: none).

    Returns: the PNG's path and the caption. A panel without any curve says so in the panel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if smooth < 1:
        raise ValueError(f"smooth must be >= 1 (a window of logged updates), got {smooth}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2))
    notes = []
    for ax, (label, setting, column, ylabel) in zip(axes, FIG3_PANELS):
        notes += [n for n in curve_panel(ax, curves, setting, column, smooth, label, ylabel) if n not in notes]
    caption = ("Fig. 3 from the result files: mean over seeds (line), band +-1 std over seeds (ddof 1; none "
               "with one seed); x: frames; "
               + (f"each seed smoothed over {smooth} logged updates (trailing mean)" if smooth > 1 else "no smoothing")
               + ". " + ("; ".join(notes) + "." if notes else "All seeds of a method have equal lengths."))
    return save_figure(fig, out_dir, "fig3", "Fig. 3", caption, bottom=0.06), caption
