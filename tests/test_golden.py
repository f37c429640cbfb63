"""Identical semantics through speed-ups (issue 9): a fixed random-policy rollout of every method's grid
stack, recomputed and compared with the fixture recorded from main before the belief was vectorised
(``tests/golden/record_golden.py`` wrote ``tests/data/golden_rollout.pt`` at commit cca5584).

Rewards, dones, terminations, the query flags, the slot masks and the graph structure of every belief
slot must be exactly equal; the belief weights equal to float32 rounding (1e-6)."""

import math
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
from record_golden import METHODS, OUT, QUERY_FAILURE, rollout  # noqa: E402

GOLDEN = torch.load(OUT, weights_only=True)


@pytest.mark.parametrize("qf", QUERY_FAILURE)
@pytest.mark.parametrize("method", METHODS)
def test_rollout_matches_the_recorded_fixture(method, qf):
    want = GOLDEN[f"{method}/qf{qf}"]
    got = rollout(method, qf)
    for key in ("reward", "done", "terminated", "queried", "phase", "mask", "digest"):
        if key in want:
            assert torch.equal(got[key], want[key]), f"{key} differs from the fixture"
    torch.testing.assert_close(got["weights"], want["weights"], atol=1e-6, rtol=0)
    assert set(want["summary"]) <= set(got["summary"])  # later metrics may add keys
    for k, v in want["summary"].items():
        g = got["summary"][k]
        assert math.isclose(g, v, rel_tol=1e-9, abs_tol=1e-9) or (math.isnan(v) and math.isnan(g)), k
