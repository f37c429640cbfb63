"""The learned camera detector (issue #12, part 3): capture perturbations, calibration metrics, training,
weights-only checkpoints and their errors at the door, and the pipe stack with ``detector="cnn"``.

The pipe tests render with the cached table (``render="cache"``, exact: tests/test_pipe_env.py) and use the
committed detector ``docs/checkpoints/cnn_detector.pt`` (scripts/train_cnn_detector.py; its test accuracy
on the env's gauge image in good camera conditions is 1.0 over 4000 capture draws, docs/results/cnn_detector.json).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from laqbl_rl import keys
from laqbl_rl.detectors import DetectorCheckpointError, GaugeCNN, load_detector, save_detector
from laqbl_rl.detectors.calibration import expected_calibration_error, fit_temperature, reliability_bins, summary
from laqbl_rl.detectors.train import TrainSettings, capture_fixed, predict_logits, train_detector
from laqbl_rl.envs import make_grid_env, make_pipe_env
from laqbl_rl.envs.pipe import GAUGE_CELL, GRID_COLS, START_CELL, UP, PipeLTLEnv, render_cell_table
from laqbl_rl.training.config import ConfigError, from_dict
from laqbl_rl.transforms.cnn_detector import CNN, CNN_POOR, GOOD_CAPTURE, POOR_CAPTURE, CaptureModel, CNNDetector

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "docs" / "checkpoints" / "cnn_detector.pt"
CLASSES = ("normal", "abnormal")


def _images(n=8, seed=0):
    return (torch.rand(n, 3, 60, 80, generator=torch.Generator().manual_seed(seed)) * 255).round() / 255


# -- capture perturbations -----------------------------------------------------------------------------------
def test_capture_default_is_identity_and_conditions_are_seeded_and_bounded():
    x = _images()
    assert torch.equal(CaptureModel()(x, torch.Generator().manual_seed(0)), x)
    for cm in (GOOD_CAPTURE, POOR_CAPTURE):
        a, b = cm(x, torch.Generator().manual_seed(1)), cm(x, torch.Generator().manual_seed(1))
        assert torch.equal(a, b) and a.shape == x.shape and 0.0 <= float(a.min()) and float(a.max()) <= 1.0
        assert torch.equal((a * 255).round() / 255, a)  # 8-bit output
        assert not torch.equal(a, cm(x, torch.Generator().manual_seed(2)))
    # poor conditions are underexposed: gain <= 0.4 (noise is zero-mean, clamping aside)
    assert float(POOR_CAPTURE(x, torch.Generator().manual_seed(3)).mean()) < 0.5 * float(x.mean())


def test_capture_shift_moves_a_dot_within_range_and_blur_spreads_it():
    x = torch.zeros(50, 3, 21, 21)
    x[:, :, 10, 10] = 1.0
    y = CaptureModel(max_shift=2)(x, torch.Generator().manual_seed(0))
    pos = [divmod(int(img[0].flatten().argmax()), 21) for img in y]
    assert all(abs(r - 10) <= 2 and abs(c - 10) <= 2 for r, c in pos) and len(set(pos)) > 1
    assert torch.equal(y.sum(dim=(1, 2, 3)), torch.full((50,), 3.0))  # one pixel per channel, nothing lost
    z = CaptureModel(blur_sigma=(1.0, 1.0))(x[:1], torch.Generator())
    assert float(z.max()) < 0.25 and abs(float(z[0, 0].sum()) - 1.0) < 0.05  # spread, mass kept (8-bit rounding aside)
    with pytest.raises(ValueError, match="lo <= hi"):
        CaptureModel(gain=(1.2, 0.8))


# -- calibration ---------------------------------------------------------------------------------------------
def test_ece_and_reliability_bins_by_hand():
    probs = torch.tensor([[0.9, 0.1], [0.82, 0.18], [0.3, 0.7], [0.45, 0.55]])
    labels = torch.tensor([0, 1, 1, 1])
    # confidences 0.9 (right), 0.82 (wrong), 0.7 (right), 0.55 (right); 15 bins of width 1/15: 13, 12, 10, 8
    bins = reliability_bins(probs, labels, 15)
    assert [i for i, c in enumerate(bins["count"]) if c] == [8, 10, 12, 13]
    assert bins["accuracy"][12] == 0.0 and bins["accuracy"][13] == 1.0 and bins["confidence"][12] == pytest.approx(0.82)
    want = (abs(1 - 0.9) + abs(0 - 0.82) + abs(1 - 0.7) + abs(1 - 0.55)) / 4
    assert expected_calibration_error(probs, labels, 15) == pytest.approx(want)
    s = summary(probs, labels)
    assert s["accuracy"] == 0.75 and s["nll"] == pytest.approx(-(math.log(0.9 * 0.18 * 0.7 * 0.55)) / 4)


def test_temperature_scaling_recovers_the_temperature_of_the_labels():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(20000, 2, generator=g) * 3
    labels = torch.multinomial(torch.softmax(logits / 2.0, -1), 1, generator=g).squeeze(1)
    assert fit_temperature(logits, labels) == pytest.approx(2.0, rel=0.08)
    over = expected_calibration_error(torch.softmax(logits, -1), labels)
    assert expected_calibration_error(torch.softmax(logits / fit_temperature(logits, labels), -1), labels) < over / 3


# -- training and checkpoints --------------------------------------------------------------------------------
def _toy(n, seed):
    """uint8 [n, 3, 60, 80]: a dark bar, horizontal (class 0) or vertical (class 1), anywhere on a light image."""
    g = torch.Generator().manual_seed(seed)
    labels = torch.arange(n) % 2
    x = torch.full((n, 3, 60, 80), 200, dtype=torch.uint8)
    for i in range(n):
        h, w = (4, 24) if labels[i] == 0 else (24, 4)
        r, c = int(torch.randint(2, 34, (1,), generator=g)), int(torch.randint(2, 54, (1,), generator=g))
        x[i, :, r: r + h, c: c + w] = 20
    return x, labels


def test_training_learns_a_toy_task_and_the_checkpoint_round_trips(tmp_path):
    torch.set_num_threads(1)
    x, y = _toy(480, 0)
    vx, vy = _toy(100, 1)
    val_x, _ = capture_fixed(vx, (GOOD_CAPTURE, GOOD_CAPTURE), 5)
    model, history = train_detector(x, y, (GOOD_CAPTURE, None), TrainSettings(epochs=6, batch_size=32),
                                    channels=(8, 16, 16), val=(val_x, vy), log=None)
    assert history[0]["val_accuracy"] < 0.7 and history[-1]["val_accuracy"] >= 0.9  # it learned
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    model.temperature.fill_(0.7)
    path = save_detector(tmp_path / "d.pt", model, CLASSES, (3, 60, 80), GOOD_CAPTURE, POOR_CAPTURE, {"note": "toy"})
    assert isinstance(torch.load(path, weights_only=True), dict)  # plain data
    loaded = load_detector(path)
    assert loaded.classes == CLASSES and loaded.capture == GOOD_CAPTURE and loaded.poor_capture == POOR_CAPTURE
    assert float(loaded.model.temperature) == pytest.approx(0.7) and loaded.info == {"note": "toy"}
    assert torch.allclose(predict_logits(loaded.model, val_x), predict_logits(model, val_x))


def _write_bad(tmp_path, kind):
    p = tmp_path / f"{kind}.pt"
    good = {"format": "laqbl_rl/cnn_detector", "version": 1, "classes": list(CLASSES), "channels": [8],
            "image_shape": [3, 60, 80], "capture": GOOD_CAPTURE.to_dict(), "poor_capture": POOR_CAPTURE.to_dict(),
            "state_dict": GaugeCNN(2, (8,)).state_dict(), "info": {}}
    if kind == "garbage":
        p.write_bytes(b"not a torch file at all")
    elif kind == "pickled_object":
        torch.save({"model": GaugeCNN()}, p)  # a module, not weights: weights_only refuses it
    elif kind == "training_checkpoint":
        torch.save({"models": {}, "config": {}}, p)
    elif kind == "missing_key":
        torch.save({k: v for k, v in good.items() if k != "state_dict"}, p)
    elif kind == "wrong_shapes":
        torch.save({**good, "channels": [16]}, p)
    elif kind == "other_classes":
        torch.save({**good, "classes": ["a", "b"]}, p)
    return p


@pytest.mark.parametrize("kind, error, match", [
    ("garbage", DetectorCheckpointError, "weights-only torch file"),
    ("pickled_object", DetectorCheckpointError, "weights-only torch file"),
    ("training_checkpoint", DetectorCheckpointError, "training checkpoint of the RL agent"),
    ("missing_key", DetectorCheckpointError, r"lacks \['state_dict'\]"),
    ("wrong_shapes", DetectorCheckpointError, "malformed"),
    ("other_classes", ValueError, r"classifies \('a', 'b'\)"),
])
def test_bad_detector_checkpoints_fail_at_the_door(tmp_path, kind, error, match):
    path = _write_bad(tmp_path, kind)
    with pytest.raises(error, match=match) as e:
        make_pipe_env(1, "ours", 0, render="cache", detector="cnn", detector_checkpoint=str(path))
    assert "scripts/train_cnn_detector.py" in str(e.value)  # names the fix


def test_missing_detector_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="detector='cnn' needs detector_checkpoint=PATH"):
        make_pipe_env(1, "ours", 0, render="cache", detector="cnn")
    with pytest.raises(FileNotFoundError, match="does not exist: train one with"):
        make_pipe_env(1, "ours", 0, render="cache", detector="cnn", detector_checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(DetectorCheckpointError, match="is not a file"):
        make_pipe_env(1, "ours", 0, render="cache", detector="cnn", detector_checkpoint=str(tmp_path))
    with pytest.raises(ValueError, match="pipe env's hand-camera images"):
        make_grid_env(1, "ours", 0, detector="cnn")


def test_training_config_checks_the_detector_at_the_door(tmp_path):
    with pytest.raises(ConfigError, match="env.detector=cnn: detector checkpoint .* does not exist"):
        from_dict({"env": {"name": "pipe", "detector": "cnn", "detector_checkpoint": str(tmp_path / "no.pt")}})
    with pytest.raises(ConfigError, match="needs env.name=pipe"):
        from_dict({"env": {"name": "grid", "detector": "cnn", "detector_checkpoint": str(COMMITTED)}})
    cfg = from_dict({"env": {"name": "pipe", "detector": "cnn", "detector_checkpoint": str(COMMITTED)}})
    assert cfg.env.detector_checkpoint == str(COMMITTED)


# -- the pipe stack ------------------------------------------------------------------------------------------
def _to_gauge(env):
    """Reset, move up from the start cell onto the gauge; returns (reset td, td after the move step)."""
    assert (START_CELL[0] - 1, START_CELL[1]) == GAUGE_CELL
    td = env.reset()
    b = env.batch_size[0]
    td.set(keys.ACTION, torch.full((b,), UP))
    td.set(keys.QUERY, torch.zeros(b, dtype=torch.long))
    out = env.step(td)["next"]
    return td, out


def test_pipe_stack_with_the_cnn_detector_writes_valid_O():
    torch.set_num_threads(1)
    env = make_pipe_env(8, "ours", 3, render="cache", detector="cnn", detector_checkpoint=str(COMMITTED),
                        p_expert=1.0, query_failure_prob=0.0)
    check_env_specs(env)
    start, at_gauge = _to_gauge(env)
    props = PipeLTLEnv.propositions
    cols = [props.index("normal"), props.index("abnormal")]
    null = len(props)
    truth = env.base_env.gauge_abnormal.long()
    assert 0 < int(truth.sum()) < 8  # both readings among the 8 episodes (seeded)
    empty = torch.nn.functional.one_hot(torch.full((8,), null), null + 1).float()
    assert torch.equal(start[keys.DETECTOR_OUTPUT], empty)  # the start cell is empty: O(null) = 1
    o = at_gauge[keys.DETECTOR_OUTPUT]
    assert torch.allclose(o.sum(-1), torch.ones(8)) and float(o.min()) >= 0.0 and float(o.max()) <= 1.0
    group = o[:, cols]
    assert torch.allclose(group.sum(-1), torch.ones(8))  # all mass on the gauge's two readings
    assert torch.equal(group.argmax(-1), truth)  # correct (good camera conditions)
    assert float(group.max(-1).values.min()) > 0.9
    assert torch.equal(at_gauge[keys.DETECTOR_KIND], torch.full((8,), CNN))
    assert bool(at_gauge[keys.UNCERTAIN_CELL].all())
    # the query step on the same cell is a new capture: another reading of the same image
    td = at_gauge.clone()
    td.set(keys.ACTION, torch.full((8,), UP))
    td.set(keys.QUERY, torch.ones(8, dtype=torch.long))
    queried = env.step(td)["next"]
    assert torch.equal(queried[keys.OBSERVATION], at_gauge[keys.OBSERVATION])
    assert not torch.equal(queried[keys.DETECTOR_OUTPUT], o)
    assert torch.equal(queried[keys.DETECTOR_OUTPUT][:, cols].argmax(-1), truth)
    env.close()


class _MeanRed(torch.nn.Module):
    """A hand-set classifier: logits (4 * mean red - 2, 0), so O(normal) = sigmoid(4 * mean red - 2)."""

    def forward(self, x):
        z = 4.0 * x[:, 0].mean(dim=(-2, -1)) - 2.0
        return torch.stack([z, torch.zeros_like(z)], -1)


def test_cnn_detector_classifies_the_current_observation_and_poor_conditions_draw_per_episode():
    from laqbl_rl.env_options import PipeOptions
    from laqbl_rl.envs.factory import stack_transforms
    from laqbl_rl.envs.pipe_factory import pipe_task_sampler

    base = PipeLTLEnv(num_envs=6, seed=1, render="cache")
    det = CNNDetector(base.propositions, base.uncertain_groups, _MeanRed(), capture=None, poor_capture=None,
                      p_good=0.5, seed=4)
    env = stack_transforms(base, "ours", 1, PipeOptions(query_failure_prob=0.0), task_sampler=pipe_task_sampler(),
                           detector=det)
    _, at_gauge = _to_gauge(env)
    image = at_gauge[keys.OBSERVATION].float() / 255.0
    want = torch.sigmoid(4.0 * image[:, 0].mean(dim=(-2, -1)) - 2.0)
    assert torch.allclose(at_gauge[keys.DETECTOR_OUTPUT][:, 0], want, atol=1e-6)
    gauge = render_cell_table()[:, GAUGE_CELL[0] * GRID_COLS + GAUGE_CELL[1]]
    assert torch.equal(at_gauge[keys.OBSERVATION], gauge[base.gauge_abnormal.long()])
    kinds = at_gauge[keys.DETECTOR_KIND]
    assert set(kinds.tolist()) == {CNN, CNN_POOR}  # p_good 0.5 over 6 episodes (seeded)
    with pytest.raises(ValueError, match=r"needs logits \[1, 2\]"):
        env2 = PipeLTLEnv(num_envs=1, seed=0, render="cache")
        stack_transforms(env2, "ours", 0, PipeOptions(), task_sampler=pipe_task_sampler(),
                         detector=CNNDetector(env2.propositions, env2.uncertain_groups, torch.nn.Flatten()))


def test_dataset_renders_balanced_perturbed_images_and_restores_the_scene():
    from laqbl_rl.detectors.dataset import PARAM_NAMES, ScenePerturbation, render_gauge_images

    table = render_cell_table()  # rendered before the perturbed images (memoised)
    pz = ScenePerturbation()
    data = render_gauge_images(6, 7, pz)
    assert data["images"].shape == (6, 3, 60, 80) and data["images"].dtype == torch.uint8
    assert sorted(data["labels"].tolist()) == [0, 0, 0, 1, 1, 1]
    params = dict(zip(PARAM_NAMES, data["params"].T))
    assert float(params["offset_v_m"].abs().max()) <= pz.offset_m
    needle = params["needle_deg"]
    assert all(lo <= float(d) <= hi for d, lab in zip(needle, data["labels"])
               for lo, hi in [pz.abnormal_deg if lab else pz.normal_deg])
    assert len({bytes(im.numpy()) for im in data["images"]}) == 6
    # the shared scene is back as it was: a live render of every gauge reading equals the table's image
    live = PipeLTLEnv(num_envs=2, seed=0, render="live")
    gauge = GAUGE_CELL[0] * GRID_COLS + GAUGE_CELL[1]
    td = live.reset()
    td.set(keys.ACTION, torch.full((2,), UP))
    obs = live.step(td)["next"][keys.OBSERVATION]
    assert torch.equal(obs, table[live.gauge_abnormal.long(), gauge])
    live.close()
