"""The grid study's report from result files (laqbl_rl.report, scripts/report_grid.py): a synthetic
results folder of 2 methods x 3 seeds with known values."""

import csv
import importlib.util
import json
import math
from pathlib import Path

import pytest
from scipy import stats

from laqbl_rl.report import PAPER_TABLE1, ResultsError, fig3, load_results, mark, table1, table1_markdown, write_report

ROOT = Path(__file__).resolve().parents[1]

# per (method, seed): RT, RCT, NEs, QFR at depth 2-4; ltl2action has a depth-5 row for seed 0 only
RT = {"ours": [1.0, 1.1, 1.2], "ltl2action": [0.5, 0.6, 0.7]}
RCT = {"ours": [0.90, 0.95, 1.00], "ltl2action": [0.40, 0.50, 0.60]}
NES = {"ours": [9.0, 10.0, 11.0], "ltl2action": [30.0, 31.0, 32.0]}
QFR = {"ours": [0.02, 0.03, None], "ltl2action": [None, None, None]}
COUNTS = {"ours": [(100, 2), (300, 9), (0, 0)]}  # (empty-cell queries, failures); ltl2action's files lack them


def _row(method, seed, depth):
    return {"run": f"runs/table1_{method}_seed{seed}", "method": method, "seed": seed, "frames": 4096,
            "depth": depth, "episodes": 1000, "return_mean": RT[method][seed], "return_std": 0.5,
            "reactivity_accuracy": RCT[method][seed], "empty_cell_visits_mean": NES[method][seed],
            "query_failure_rate": 0.01 * (seed + 1), "qfr": QFR[method][seed],
            **(dict(zip(("empty_queries", "empty_query_failures"), COUNTS[method][seed])) if method in COUNTS else {})}


def _curve(path, rows, reactivity_blank_at=None):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frames", "return_mean", "train/reactivity", "action/entropy"])
        for i in range(rows):
            w.writerow([2048 * (i + 1), 0.1 * i, "" if i == reactivity_blank_at else 0.5, 1.0])


@pytest.fixture
def study(tmp_path):
    (tmp_path / "runs").mkdir()
    (tmp_path / "curves").mkdir()
    for method in RT:
        for seed in range(3):
            rows = [_row(method, seed, "2-4")] + ([_row(method, seed, "5")] if method == "ours" or seed == 0 else [])
            run = {"setting": "table1", "method": method, "seed": seed, "frames": 4096 + seed, "wall_s": 1800.0,
                   "machine": "test box", "config": {"method": method, "seed": seed}, "eval": rows}
            (tmp_path / "runs" / f"table1_{method}_seed{seed}.json").write_text(json.dumps(run))
            for setting in ("fig3b", "table1"):
                short = method == "ltl2action" and seed == 2 and setting == "fig3b"
                _curve(tmp_path / "curves" / f"{setting}_{method}_seed{seed}.csv", 4 if short else 5,
                       reactivity_blank_at=0)
    return tmp_path


def _welch_p(a, b):
    """Welch's t-test by hand (Welch-Satterthwaite degrees of freedom), two-sided."""
    na, nb = len(a), len(b)
    ma, mb = sum(a) / na, sum(b) / nb
    va = sum((x - ma) ** 2 for x in a) / (na - 1) / na
    vb = sum((x - mb) ** 2 for x in b) / (nb - 1) / nb
    t = (ma - mb) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (na - 1) + vb**2 / (nb - 1))
    return 2 * stats.t.sf(abs(t), df)


def _by(rows, depth, method):
    (row,) = [r for r in rows if r["depth"] == depth and r["method"] == method]
    return row


def test_table1_means_stds_and_t_tests(study):
    rows = table1(load_results(study))
    assert len(rows) == 8  # 2 depths x the 4 methods, missing ones included
    ours, base = _by(rows, "2-4", "ours"), _by(rows, "2-4", "ltl2action")
    assert ours["seeds"] == 3 and (ours["frames_min"], ours["frames_max"]) == (4096, 4098)
    assert ours["rt_mean"] == pytest.approx(1.1) and ours["rt_std"] == pytest.approx(0.1)  # ddof 1
    assert base["rt_mean"] == pytest.approx(0.6) and base["rt_std"] == pytest.approx(0.1)
    assert base["rct_mean"] == pytest.approx(50.0) and base["rct_std"] == pytest.approx(10.0)
    assert ours["nes_mean"] == pytest.approx(10.0) and ours["nes_std"] == pytest.approx(1.0)
    # pooled over episodes: every seed's std 0.5 around its mean
    assert ours["rt_episode_std"] == pytest.approx(math.sqrt(0.25 + 0.02 / 3))
    # QFR: mean over the seeds where it is defined; n.a. where no seed queried an empty cell
    assert ours["qfr_mean"] == pytest.approx(2.5) and ours["qfr_seeds"] == 2
    assert ours["qfr_pooled"] == pytest.approx(100 * 11 / 400)  # over all queries, not a mean of seeds
    assert base["qfr_mean"] is None and base["qfr_seeds"] == 0 and base["qfr_pooled"] is None
    assert base["failed_mean"] == pytest.approx(2.0)
    # Welch's t-test against ours, p computed independently; the paper's marks
    assert base["p_rt"] == pytest.approx(_welch_p(RT["ltl2action"], RT["ours"]), rel=1e-9)
    assert base["p_rct"] == pytest.approx(_welch_p([40, 50, 60], [90, 95, 100]), rel=1e-9)
    assert (base["mark_rt"], base["mark_rct"], base["mark_nes"]) == ("*", "†", "**")  # p .0036, .0065, 1.4e-5
    assert ours["p_rt"] is None and ours["mark_rt"] == ""
    # one ltl2action seed at depth 5: no test; regular_query has no runs at all
    five = _by(rows, "5", "ltl2action")
    assert five["seeds"] == 1 and five["rt_std"] is None and five["p_rt"] is None and five["mark_rt"] == "n/a"
    missing = _by(rows, "2-4", "regular_query")
    assert missing["seeds"] == 0 and missing["rt_mean"] is None
    assert missing["paper_rct"] == PAPER_TABLE1["2-4"]["regular_query"]["rct"] == 64.5


def test_marks_follow_the_paper():
    assert [mark(p) for p in (1e-4, 0.001, 0.01, 0.2, None)] == ["**", "*", "†", "", "n/a"]


def test_markdown_has_the_paper_columns_and_missing_rows(study):
    md = table1_markdown(table1(load_results(study)))
    assert "| RT (paper) |" in md and "| QFR % (paper) |" in md
    line = next(ln for ln in md.splitlines() if ln.startswith("| 2-4 | ltl2action |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[4] == "0.60 ± 0.10 [0.51]*" and cells[5] == "0.99 ± 0.51"  # ours, then the paper's
    assert cells[6] == "50.0 ± 10.0†" and cells[7] == "49.1**"
    assert cells[10] == "n.a." and cells[11] == "2.7"
    ours = next(ln for ln in md.splitlines() if ln.startswith("| 2-4 | ours |")).split(" | ")
    assert ours[10] == "2.8" and ours[11] == "2.6"  # pooled 11/400
    reg = next(ln for ln in md.splitlines() if ln.startswith("| 2-4 | regular_query |"))
    assert "| 0 | — | missing | 0.99 ± 0.46 |" in reg
    assert "(n/a)" in next(ln for ln in md.splitlines() if ln.startswith("| 5 | ltl2action |"))
    assert "3.0 h in all; machines: test box" in md  # 6 runs x 1800 s


def test_report_writes_table_and_figure_files(study, tmp_path):
    figs = tmp_path / "figs"
    written = write_report(study, figs, smooth=2)
    with open(written["table1.csv"]) as f:
        rows = list(csv.DictReader(f))
    ours = next(r for r in rows if r["depth"] == "2-4" and r["method"] == "ours")
    assert float(ours["rt_mean"]) == pytest.approx(1.1) and ours["p_rt"] == ""
    assert "ours" in written["table1.md"].read_text()
    png = figs / "fig3.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    caption = (figs / "fig3.md").read_text()
    assert "fig3b/ltl2action truncated to 4 rows" in caption and "smoothed over 2" in caption


def test_fig3_refuses_seeds_logged_at_other_frames(study, tmp_path):
    results = load_results(study)
    results.curves[("fig3b", "ours", 1)]["frames"] = results.curves[("fig3b", "ours", 1)]["frames"] + 1
    with pytest.raises(ResultsError, match=r"fig3b_ours_seed1\.csv: logged at other frame counts"):
        fig3(results.curves, tmp_path / "f")
    del results.curves[("fig3b", "ours", 1)]
    del results.curves[("table1", "ours", 0)]["return_mean"]
    with pytest.raises(ResultsError, match=r"table1_ours_seed0\.csv: no column 'return_mean'"):
        fig3(results.curves, tmp_path / "f")


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "runs" / "table1_ours_seed1.json").write_text("{not json"),
     r"table1_ours_seed1\.json: not valid JSON"),
    (lambda d: (d / "runs" / "table1_ours_seed1.json").write_text(json.dumps({"setting": "table1"})),
     r"table1_ours_seed1\.json: no 'method' key"),
    (lambda d: (d / "runs" / "table1_ours_seed1.json").write_text(json.dumps(
        {"setting": "table1", "method": "ours", "seed": 1, "frames": 1, "eval": [{"depth": "7"}]})),
     r"table1_ours_seed1\.json: eval\[0\] must be an object with 'depth'"),
    (lambda d: (d / "runs" / "table1_ours_seed0.json").rename(d / "runs" / "table1_ours_seed9.json"),
     r"table1_ours_seed9\.json: .* should be named table1_ours_seed0\.json"),
    (lambda d: (d / "curves" / "fig3b_ours_seed0.csv").write_text("frames,return_mean\n2048,abc\n"),
     r"fig3b_ours_seed0\.csv, line 2, column 'return_mean': not a number: 'abc'"),
    (lambda d: (d / "curves" / "fig3b_ours_seed0.csv").write_text("step,return_mean\n2048,1\n"),
     r"fig3b_ours_seed0\.csv: the header must start with 'frames'"),
])
def test_malformed_files_are_named(study, damage, message):
    damage(study)
    with pytest.raises(ResultsError, match=message):
        load_results(study)


def _script():
    spec = importlib.util.spec_from_file_location("report_grid", ROOT / "scripts" / "report_grid.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_script_errors_clearly_and_writes_from_results(study, tmp_path, capsys):
    main = _script().main
    assert main(["--from-results", str(tmp_path / "empty")]) == 2
    assert "no run files in" in capsys.readouterr().err
    (study / "runs" / "table1_ours_seed2.json").write_text("[]")
    assert main(["--from-results", str(study), "--figures-dir", str(tmp_path / "f")]) == 2
    assert "table1_ours_seed2.json: expected a JSON object" in capsys.readouterr().err
    (study / "runs" / "table1_ours_seed2.json").unlink()
    assert main(["--from-results", str(study), "--figures-dir", str(tmp_path / "f")]) == 0
    assert (study / "table1.md").exists() and (study / "table1.csv").exists() and (tmp_path / "f" / "fig3.png").exists()


def test_fig3_columns_are_names_the_trainer_logs():
    """The curve columns Fig. 3 reads are the names the trainer logs (and the sweep copies into curves/)."""
    from tensordict import TensorDict

    from laqbl_rl.report import FIG3_PANELS
    from laqbl_rl.training.trainer import _log

    logged = _log(None, 2048, {"return_mean": 1.0, "reactivity": 0.5, "qfr": None}, {}, 1.0, TensorDict({}, [4]), None)
    assert {column for _, _, column, _ in FIG3_PANELS} <= set(logged)
    assert "train/qfr" not in logged  # None (no query on an empty cell) is not logged
