"""The ``device`` key (issue 9's GPU path): the update's models on ``device``, the envs, the belief and the
collector's policy on the CPU, the trained weights copied back after every update.

No GPU is needed: the copy path is forced on the CPU (a separate set of weights the update trains), and it
must train exactly as the shared path does; the checks at the door are driven by a patched CUDA query."""

import pytest
import torch

from laqbl_rl.training import ConfigError, from_dict, load_checkpoint, train
from laqbl_rl.training import trainer as trainer_module
from laqbl_rl.training.config import check_device
from laqbl_rl.training.run_dir import config_differences

TINY = {"env": {"num_envs": 8}, "collector": {"frames_per_batch": 512, "total_frames": 1536,
                                              "async_collection": False},
        "logger": {"progress_bar": False, "checkpoint_interval": 1}}


def _tiny(log_dir, **extra):
    return from_dict({**TINY, **extra, "logger": {**TINY["logger"], "log_dir": str(log_dir)}})


def test_cpu_is_the_default_and_cpu_devices_pass():
    assert from_dict({}).device == "cpu"
    assert check_device("cpu") == torch.device("cpu")


@pytest.mark.parametrize("device, message", [
    ("cuda", "torch.cuda.is_available() is False"),
    ("cuda:0", "train with device=cpu"),
    ("mps", "not on mps"),
    ("gpu please", "is not a torch device"),
])
def test_device_without_that_hardware_is_refused_at_the_door(tmp_path, monkeypatch, device, message):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        if "cuda" in device:  # a CUDA name is valid config (a GPU checkpoint evaluates here): training refuses it
            train(_tiny(tmp_path, device=device))
        else:
            from_dict({"device": device})
    assert not any(tmp_path.iterdir())  # refused before a run folder was made


def test_cuda_index_beyond_the_machines_devices_is_refused(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    with pytest.raises(ConfigError, match=r"1 CUDA device\(s\).*cuda:0 \.\. cuda:0"):
        check_device("cuda:3")
    assert check_device("cuda:0") == torch.device("cuda:0")


def test_a_gpu_runs_config_is_read_on_a_cpu_machine_and_may_resume_on_the_cpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    from laqbl_rl.training import to_dict

    here = from_dict({})
    saved = {**to_dict(here), "device": "cuda:0"}
    assert from_dict(saved).device == "cuda:0"  # evaluation and resumption read it without a GPU
    assert config_differences(saved, here) == []


def test_copy_weights_copies_in_place_and_refuses_other_layouts():
    torch.manual_seed(0)
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    storage = b.weight.data_ptr()
    trainer_module.copy_weights_(b, a)
    assert torch.equal(a.weight, b.weight) and torch.equal(a.bias, b.bias)
    assert b.weight.data_ptr() == storage  # the collector's (shared) tensors are written, not replaced
    with pytest.raises(RuntimeError, match="different layouts"):
        trainer_module.copy_weights_(torch.nn.Linear(3, 2, bias=False), a)


def test_update_on_its_own_copy_trains_exactly_as_on_the_shared_weights(tmp_path, monkeypatch):
    """The path a GPU takes, on the CPU: the update trains a copy; after each update the collector's models get
    its weights. Same seeds, same batches: the same checkpoint, bit for bit, as the one-set-of-weights path. Had
    the weights not gone back, the second and third batches would be collected by the initial policy."""
    shared = _tiny(tmp_path / "shared")
    train(shared)
    copies = []

    def always_copy(models, device):
        out = trainer_module.copy.deepcopy(models).to(device)
        copies.append((models, out))
        return out

    monkeypatch.setattr(trainer_module, "learner_models", always_copy)
    separate = _tiny(tmp_path / "separate")
    train(separate)
    assert len(copies) == 1 and copies[0][0] is not copies[0][1]
    a = load_checkpoint(tmp_path / "shared" / shared.run_name / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "separate" / separate.run_name / "checkpoint.pt")
    assert a["frames"] == b["frames"] == 1536 and a["updates"] == b["updates"] == 3
    assert a["models"].keys() == b["models"].keys()
    for name, t in a["models"].items():
        assert torch.equal(t, b["models"][name]), name
    # the collector's models (what the checkpoint holds) are the trained copy's, not the initial weights
    collector_models, trained = copies[0]
    for name, t in trained.state_dict().items():
        assert torch.equal(t, collector_models.state_dict()[name]), name
    for actor in ("action", "query"):
        assert a["optimizers"][actor]["state"].keys() == b["optimizers"][actor]["state"].keys()
        for k, s in a["optimizers"][actor]["state"].items():
            assert torch.equal(s["exp_avg"], b["optimizers"][actor]["state"][k]["exp_avg"])


def test_the_update_runs_on_the_batch_device(tmp_path):
    """``_advantages`` and ``update_actor`` make their tensors on the batch's device (here the CPU; on a GPU the
    batch arrives there), so a device mismatch cannot hide in a default-device ``torch.zeros``."""
    import inspect

    for fn in (trainer_module._advantages, trainer_module.update_actor):
        src = inspect.getsource(fn)
        for ctor in ("torch.zeros(", "torch.ones(", "torch.randperm("):
            for line in (x for x in src.splitlines() if ctor in x):
                assert "device=" in line, (fn.__name__, line.strip())
