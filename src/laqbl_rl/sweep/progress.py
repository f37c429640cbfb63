"""The sweep's one progress display, driven from the driver process: runs done / running / left / failed and
the frames trained so far against the sweep's total.

:class:`SweepProgress` holds the state; the frames of a run not yet finished are read from its run folder
(the last step of ``logs/scalars/fps.csv``, which the trainer appends after every update), so the display
needs nothing from the trials but their files. On a terminal it is a tqdm bar; otherwise (``make`` into a
log file, CI) a line every ``interval_s`` seconds and at every change of a run's state.
:func:`tune_callback` makes the Ray Tune ``Callback`` that feeds it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TextIO

__all__ = ["SweepProgress", "last_logged_frames", "tune_callback"]


def last_logged_frames(run_dir: str | Path) -> int:
    """The frames at the run's last logged update (0 without logs)."""
    path = Path(run_dir) / "logs" / "scalars" / "fps.csv"
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            f.seek(max(f.tell() - 256, 0))
            lines = [line for line in f.read().decode(errors="replace").splitlines() if "," in line]
        return int(float(lines[-1].split(",", 1)[0])) if lines else 0
    except (OSError, ValueError):
        return 0


class SweepProgress:
    """``runs``: name -> (run folder, target frames) of every trial of the sweep; ``done``: the names already
    finished before it started (counted done, their frames at target)."""

    def __init__(self, runs: dict[str, tuple[Path, int]], done: set[str] = frozenset(), interval_s: float = 30.0,
                 stream: TextIO | None = None, bar: bool | None = None):
        self.runs = runs
        self.state = {name: ("done" if name in done else "left") for name in runs}
        self.interval_s = interval_s
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.monotonic()
        self._last = -float("inf")
        self._bar = None
        self._printed = None
        use_bar = bar if bar is not None else getattr(self.stream, "isatty", lambda: False)()
        if use_bar:
            from tqdm import tqdm

            # the rate tqdm shows: the frames trained since this sweep started, over its time
            self._bar = tqdm(total=self.total_frames, initial=self.frames(), unit="frames", file=self.stream,
                             dynamic_ncols=True, desc="sweep", unit_scale=True)

    @property
    def total_frames(self) -> int:
        return sum(target for _, target in self.runs.values())

    def frames(self) -> int:
        """Frames trained so far over all runs (a finished run counts its target)."""
        return sum(target if self.state[n] == "done" else min(last_logged_frames(d), target)
                   for n, (d, target) in self.runs.items())

    def counts(self) -> dict[str, int]:
        out = dict.fromkeys(("done", "running", "left", "failed"), 0)
        for s in self.state.values():
            out[s] += 1
        return out

    def line(self) -> str:
        c, frames, total = self.counts(), self.frames(), self.total_frames
        elapsed = time.monotonic() - self.t0
        return (f"[sweep] runs: {c['done']} done, {c['running']} running, {c['left']} left"
                + (f", {c['failed']} failed" if c["failed"] else "")
                + f" (of {len(self.runs)}) | frames {frames:,} / {total:,} ({100 * frames / max(total, 1):.1f}%)"
                + f" | {time.strftime('%H:%M:%S', time.gmtime(elapsed))} elapsed")

    def set_state(self, name: str, state: str) -> None:
        if name in self.state and self.state[name] != state:
            self.state[name] = state
            self.show(force=True)

    def show(self, force: bool = False) -> None:
        """Render now if ``force`` or the interval passed (1 s for the bar)."""
        now = time.monotonic()
        if not force and now - self._last < (1.0 if self._bar is not None else self.interval_s):
            return
        self._last = now
        if self._bar is not None:
            c = self.counts()
            self._bar.update(max(self.frames() - self._bar.n, 0))
            self._bar.set_postfix_str(f"runs {c['done']} done, {c['running']} running, {c['left']} left"
                                      + (f", {c['failed']} failed" if c["failed"] else ""), refresh=False)
            self._bar.refresh()
        else:
            self._print()

    def _print(self) -> None:
        line = self.line()
        if line != self._printed:
            print(line, file=self.stream, flush=True)
            self._printed = line

    def close(self) -> None:
        if self._bar is not None:
            self.show(force=True)
            self._bar.close()
            self._bar = None
        self._print()


def tune_callback(progress: SweepProgress):
    """A Ray Tune ``Callback`` that moves each trial's state in ``progress`` and renders it at each step of
    Tune's loop (throttled by :meth:`SweepProgress.show`)."""
    from ray import tune

    class _Progress(tune.Callback):
        def on_trial_start(self, iteration, trials, trial, **info):
            progress.set_state(trial.config["trial"]["name"], "running")

        def on_trial_recover(self, iteration, trials, trial, **info):
            progress.set_state(trial.config["trial"]["name"], "left")

        def on_trial_complete(self, iteration, trials, trial, **info):
            progress.set_state(trial.config["trial"]["name"], "done")

        def on_trial_error(self, iteration, trials, trial, **info):
            progress.set_state(trial.config["trial"]["name"], "failed")

        def on_step_end(self, iteration, trials, **info):
            progress.show()

    return _Progress()
