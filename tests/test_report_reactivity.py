"""The reactivity table (issue #8's evidence: what the agent does after the ab reading, per detector kind)
and the pipe study's Fig. 6 (issue #12), from a synthetic results folder with known values."""

import importlib.util
import json
from pathlib import Path

import pytest
from scipy import stats

from laqbl_rl.report import ISSUE8_TARGETS, fig6, load_results, reactivity_markdown, reactivity_table, write_report

ROOT = Path(__file__).resolve().parents[1]

# per method, seed: (Expert correct, Beginner correct) at depth 2-4; RCT is their mean (equal episode counts)
HALVES = {"ours": [(0.90, 0.80), (0.95, 0.85), (1.00, 0.90)], "ltl2action": [(0.95, 0.05), (0.90, 0.10), (0.85, 0.0)]}


def _row(method, seed, depth):
    e, b = HALVES[method][seed]
    if depth == "5":
        e, b = e / 2, b / 2
    return {"method": method, "seed": seed, "frames": 4096, "depth": depth, "episodes": 1000,
            "return_mean": 1.0 + 0.1 * seed, "return_std": 0.4, "reactivity_accuracy": (e + b) / 2,
            "reactivity": 0.5, "success_rate": 0.9, "empty_cell_visits_mean": 5.0, "query_failure_rate": 0.0,
            "qfr": None, "expert/reactivity_accuracy": e, "beginner/reactivity_accuracy": b,
            "expert/wrong_branch": 0.01 * seed, "expert/return_mean": 1.2, "beginner/return_mean": 0.8 + 0.1 * seed}


@pytest.fixture
def study(tmp_path):
    (tmp_path / "runs").mkdir()
    (tmp_path / "curves").mkdir()
    for setting in ("fig3b", "table1"):
        for method in HALVES:
            for seed in range(3):
                depths = ("2-4", "5") if setting == "table1" else ("2-4",)
                run = {"setting": setting, "method": method, "seed": seed, "frames": 4096, "wall_s": 600.0 * (seed + 1),
                       "machine": "test box", "config": {}, "eval": [_row(method, seed, d) for d in depths]}
                (tmp_path / "runs" / f"{setting}_{method}_seed{seed}.json").write_text(json.dumps(run))
                lines = ["frames,return_mean,train/reactivity",
                         *(f"{2048 * (i + 1)},{0.1 * i + seed},0.5" for i in range(6))]
                (tmp_path / "curves" / f"{setting}_{method}_seed{seed}.csv").write_text("\n".join(lines) + "\n")
    return tmp_path


def _by(rows, setting, depth, method):
    (row,) = [r for r in rows if (r["setting"], r["depth"], r["method"]) == (setting, depth, method)]
    return row


def test_reactivity_rows_split_rct_by_detector_and_test_against_ours(study):
    rows = reactivity_table(load_results(study))
    # fig3b has depth 2-4 only, table1 both: methods without runs are left out
    assert [(r["setting"], r["depth"], r["method"]) for r in rows] == [
        ("fig3b", "2-4", "ours"), ("fig3b", "2-4", "ltl2action"), ("table1", "2-4", "ours"),
        ("table1", "2-4", "ltl2action"), ("table1", "5", "ours"), ("table1", "5", "ltl2action")]
    ours, base = _by(rows, "fig3b", "2-4", "ours"), _by(rows, "fig3b", "2-4", "ltl2action")
    assert ours["expert_correct_mean"] == pytest.approx(95.0) and ours["beginner_correct_mean"] == pytest.approx(85.0)
    assert ours["rct_seeds"] == pytest.approx([85.0, 90.0, 95.0]) and ours["rct_std"] == pytest.approx(5.0)
    assert base["beginner_correct_seeds"] == pytest.approx([5.0, 10.0, 0.0])
    p = stats.ttest_ind([50.0, 50.0, 42.5], [85.0, 90.0, 95.0], equal_var=False).pvalue
    assert base["p_rct"] == pytest.approx(p) and p < 0.0005 and base["mark_rct"] == "**"
    assert ours["p_rct"] is None and ours["mark_rct"] == ""
    assert ours["wall_s_mean"] == pytest.approx(1200.0) and ours["seed_ids"] == [0, 1, 2]
    assert ours["target"] == ISSUE8_TARGETS[("fig3b", "2-4", "ours")] == "reactivity 0.4-0.6, RCT >= 90%"
    assert _by(rows, "table1", "5", "ltl2action")["target"] == ""
    assert _by(rows, "table1", "5", "ours")["rct_mean"] == pytest.approx(45.0)


def test_reactivity_markdown_shows_per_seed_rct_and_targets(study):
    md = reactivity_markdown(reactivity_table(load_results(study), settings=("fig3b",)))
    line = next(ln for ln in md.splitlines() if ln.startswith("| fig3b | 2-4 | ours |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[5] == "20 min" and cells[7] == "1.20 ± 0.00 / 0.90 ± 0.10"
    assert cells[8] == "90.0 ± 5.0" and cells[9] == "85.0, 90.0, 95.0"
    assert cells[10] == "95.0 ± 5.0" and cells[11] == "85.0 ± 5.0" and cells[-1] == "reactivity 0.4-0.6, RCT >= 90%"
    assert "| table1 |" not in md


def test_grid_report_writes_the_reactivity_table(study, tmp_path):
    written = write_report(study, tmp_path / "figs")
    text = written["reactivity.md"].read_text()
    assert "| fig3b | 2-4 | ltl2action |" in text and "| table1 | 5 | ours |" in text


def test_fig6_draws_both_panels_and_writes_its_table(study, tmp_path):
    path, caption = fig6(load_results(study), tmp_path / "f", smooth=2)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    md = (tmp_path / "f" / "fig6.md").read_text()
    assert md.startswith("![Fig. 6](fig6.png)") and "smoothed over 2" in caption
    assert "| table1 | 2-4 | ltl2action |" in md and "| fig3b |" not in md  # the figure's setting only
    assert "issue 8 target" not in md  # the grid's targets are not the pipe's
    with pytest.raises(ValueError, match="no run of setting 'fig3a' evaluated at depth '2-4'.*settings there"):
        fig6(load_results(study), tmp_path / "g", setting="fig3a")


def test_report_pipe_script_errors_clearly(study, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("report_pipe", ROOT / "scripts" / "report_pipe.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--from-results", str(tmp_path / "nothing")]) == 2
    assert "no run files in" in capsys.readouterr().err
    assert module.main(["--from-results", str(study), "--setting", "fig3a", "--figures-dir", str(tmp_path / "f")]) == 2
    assert "no run of setting 'fig3a'" in capsys.readouterr().err
    assert module.main(["--from-results", str(study), "--figures-dir", str(tmp_path / "f")]) == 0
    assert (tmp_path / "f" / "fig6.png").is_file()
