"""Reading a grid study's result files (issue #11's contract, written by the sweep), with a clear error
naming the file and what is wrong when one is malformed.

Layout of a results folder ``DIR`` (``docs/results/grid_study/``):

==============================================  ==========================================================
``DIR/runs/<setting>_<method>_seed<s>.json``    one finished trial: ``setting`` (str), ``method`` (one of
                                                :data:`~laqbl_rl.methods.METHODS`), ``seed`` (int),
                                                ``frames`` (int), ``wall_s`` (float), ``machine`` (str),
                                                ``config`` (dict), ``eval`` (a list of rows, one per
                                                ``depth`` "2-4" / "5", the keys of
                                                ``laqbl_rl.paper_eval.eval_run``: ``return_mean``,
                                                ``return_std``, ``reactivity_accuracy``,
                                                ``empty_cell_visits_mean``, ``query_failure_rate``,
                                                ``qfr``, ...; a value may be ``null``)
``DIR/curves/<setting>_<method>_seed<s>.csv``   the training curve: header ``frames,<scalar>,...`` (the
                                                trainer's logged names: ``return_mean``,
                                                ``train/reactivity``, ...), one row per logged update;
                                                an empty cell is a scalar not logged at that update (NaN)
==============================================  ==========================================================

``wall_s`` and ``machine`` may be absent (shown as unknown); everything else above is required.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..methods import METHODS

__all__ = ["DEPTHS", "Results", "ResultsError", "load_results"]

DEPTHS = ("2-4", "5")  #: the evaluation depths of Table I: the training distribution, out of distribution
_CURVE_NAME = re.compile(r"^(?P<setting>[A-Za-z0-9-]+)_(?P<method>[a-z0-9_]+)_seed(?P<seed>\d+)\.csv$")


class ResultsError(ValueError):
    """A results folder or file that does not follow the contract; the message names the file."""


@dataclass
class Results:
    """The parsed result files of a study.

    Attributes:
        root: the results folder.
        runs: ``{(setting, method, seed): run dict}`` as in the JSON file, ``eval`` turned into
            ``{depth: row}``.
        curves: ``{(setting, method, seed): {column: float64 array [T]}}``, ``frames`` first; NaN where a
            scalar was not logged.
    """

    root: Path
    runs: dict[tuple[str, str, int], dict] = field(default_factory=dict)
    curves: dict[tuple[str, str, int], dict[str, np.ndarray]] = field(default_factory=dict)

    def settings(self) -> list[str]:
        return sorted({k[0] for k in (*self.runs, *self.curves)})

    def runs_at(self, setting: str, method: str, depth: str) -> list[dict]:
        """The runs of ``(setting, method)`` that have an eval row at ``depth``, in seed order."""
        return [run for (s, m, _), run in sorted(self.runs.items())
                if s == setting and m == method and depth in run["eval"]]


def load_results(root: str | Path) -> Results:
    """Read ``root/runs/*.json`` and ``root/curves/*.csv``. Raises :class:`ResultsError` when ``root`` has
    no run file, or when a file is malformed (the message says which file and what is wrong)."""
    root = Path(root)
    run_dir = root / "runs"
    files = sorted(run_dir.glob("*.json")) if run_dir.is_dir() else []
    if not files:
        raise ResultsError(f"no run files in {run_dir} (expected runs/<setting>_<method>_seed<s>.json, written by "
                           f"the sweep: make reproduce-grid); pass --from-results the study folder, e.g. "
                           f"docs/results/grid_study")
    out = Results(root)
    for path in files:
        run = _read_run(path)
        out.runs[(run["setting"], run["method"], run["seed"])] = run
    curve_dir = root / "curves"
    for path in sorted(curve_dir.glob("*.csv")) if curve_dir.is_dir() else []:
        m = _CURVE_NAME.match(path.name)
        if m is None or m["method"] not in METHODS:
            raise ResultsError(f"{path}: the name is not <setting>_<method>_seed<s>.csv with a method of {METHODS}")
        out.curves[(m["setting"], m["method"], int(m["seed"]))] = _read_curve(path)
    return out


def _read_run(path: Path) -> dict:
    try:
        run = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ResultsError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(run, dict):
        raise ResultsError(f"{path}: expected a JSON object, found {type(run).__name__}")
    types = {"setting": str, "method": str, "seed": int, "frames": int, "eval": list}
    for key, typ in types.items():
        if key not in run:
            raise ResultsError(f"{path}: no {key!r} key (a run file has {sorted(types)}, wall_s, machine, config)")
        if not isinstance(run[key], typ) or isinstance(run[key], bool):
            raise ResultsError(f"{path}: {key!r} must be {typ.__name__}, found {run[key]!r}")
    if run["method"] not in METHODS:
        raise ResultsError(f"{path}: unknown method {run['method']!r}; the methods are {METHODS}")
    want = f"{run['setting']}_{run['method']}_seed{run['seed']}.json"
    if path.name != want:
        raise ResultsError(f"{path}: its setting/method/seed say the file should be named {want}")
    rows = {}
    for i, row in enumerate(run["eval"]):
        if not isinstance(row, dict) or row.get("depth") not in DEPTHS:
            raise ResultsError(f"{path}: eval[{i}] must be an object with 'depth' one of {DEPTHS}, found {row!r}")
        if row["depth"] in rows:
            raise ResultsError(f"{path}: two eval rows for depth {row['depth']}")
        for key, value in row.items():
            if key in ("return_mean", "return_std", "reactivity_accuracy", "empty_cell_visits_mean",
                       "query_failure_rate", "qfr", "empty_queries", "empty_query_failures") and value is not None:
                if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                    raise ResultsError(f"{path}: eval[{i}] (depth {row['depth']}): {key} must be a finite number "
                                       f"or null, found {value!r}")
        if not isinstance(row.get("return_mean"), int | float):
            raise ResultsError(f"{path}: eval[{i}] (depth {row['depth']}) has no return_mean")
        rows[row["depth"]] = row
    return {**run, "eval": rows}


def _read_curve(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        lines = list(csv.reader(f))
    if not lines or not lines[0] or lines[0][0] != "frames":
        found = lines[0][:3] if lines else "nothing"
        raise ResultsError(f"{path}: the header must start with 'frames' (found {found})")
    header = lines[0]
    if len(set(header)) != len(header):
        raise ResultsError(f"{path}: repeated column names in the header")
    cols = [[] for _ in header]
    for n, row in enumerate(lines[1:], start=2):
        if len(row) != len(header):
            raise ResultsError(f"{path}, line {n}: {len(row)} fields, the header has {len(header)}")
        for j, cell in enumerate(row):
            if cell == "" and j > 0:
                cols[j].append(math.nan)
                continue
            try:
                cols[j].append(float(cell))
            except ValueError:
                raise ResultsError(f"{path}, line {n}, column {header[j]!r}: not a number: {cell!r}") from None
    out = {name: np.asarray(col, dtype=np.float64) for name, col in zip(header, cols)}
    if len(out["frames"]) == 0:
        raise ResultsError(f"{path}: no rows")
    if (np.diff(out["frames"]) <= 0).any():
        raise ResultsError(f"{path}: 'frames' must increase from row to row")
    return out
