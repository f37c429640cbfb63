"""Task priority (training.task_priority, collector.task_priority_*): the weights' formula, the switch counts
from hand-built batches, the sampler's weighted draws and ``task_index``, the config's checks, and the trainer
applying and saving it."""

import math
import random

import pytest
import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.ltl.samplers import TaskSubsetSampler, make_sampler
from laqbl_rl.training import ConfigError, from_dict, load_checkpoint, train
from laqbl_rl.training.guided import GUIDED
from laqbl_rl.training.task_priority import TaskPriority, priority_weights
from laqbl_rl.transforms import BEGINNER, EXPERT, belief_transform_of

SYNC = {"async_collection": False, "frames_per_batch": 1024, "total_frames": 3072}


# -- the weights -----------------------------------------------------------------------------------
def test_priority_weights_by_hand():
    gap = torch.tensor([0.0, 0.5, 1.0, -0.3])  # s = 1, 0.5, 0.001 (eps), 1 (a negative gap counts as 0)
    s = torch.tensor([1.0, 0.5, 1e-3, 1.0], dtype=torch.float64)
    assert torch.allclose(priority_weights(gap, 1.0, 0.0), s / s.sum())
    assert torch.allclose(priority_weights(gap, 0.5, 0.0), s**2 / (s**2).sum())  # T = 1/2: squared scores
    mixed = priority_weights(gap, 0.5, 0.2)
    assert torch.allclose(mixed, 0.2 / 4 + 0.8 * s**2 / (s**2).sum())
    assert float(mixed.sum()) == pytest.approx(1.0) and float(mixed.min()) >= 0.2 / 4
    # equal gaps (every gap 0 at the start): uniform, whatever T
    uniform = torch.full((5,), 0.2, dtype=torch.float64)
    assert torch.allclose(priority_weights(torch.full((5,), 0.3), 0.01, 0.0), uniform)
    # a tiny temperature concentrates on the smallest gap without overflowing
    sharp = priority_weights(torch.tensor([0.1, 0.9]), 1e-3, 0.0)
    assert torch.isfinite(sharp).all() and float(sharp[0]) == pytest.approx(1.0)


@pytest.mark.parametrize("args, message", [
    ((torch.zeros(3), 0.0, 0.2), r"temperature must be > 0"),
    ((torch.zeros(3), 1.0, 1.5), r"uniform .* must be in \[0, 1\]"),
])
def test_priority_weights_bad_arguments(args, message):
    with pytest.raises(ValueError, match=message):
        priority_weights(*args)


@pytest.mark.parametrize("kwargs, message", [
    ({"n_tasks": 1}, r"at least 2 tasks"),
    ({"window": 0}, r"window \(updates\) must be >= 1"),
    ({"prior_episodes": -1.0}, r"prior_episodes \(m\) must be >= 0"),
    ({"temperature": -1.0}, r"temperature must be > 0"),
])
def test_task_priority_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TaskPriority(**{"n_tasks": 3, "num_envs": 2, "temperature": 0.5, **kwargs})


# -- the counts ------------------------------------------------------------------------------------
def _batch(rows: list[list[dict]]) -> TensorDict:
    """A [B, T] batch; each step a dict with ``end`` (the episode ended: kind, task, ab, outcome) or not, and
    ``guided`` / ``ab_before`` (the move was guided / a reading came before it)."""
    b, t = len(rows), len(rows[0])
    z = lambda dtype=torch.bool: torch.zeros(b, t, dtype=dtype)
    root = {GUIDED: z(), keys.UNCERTAIN_QUERY_COUNT: z(torch.int64)}
    nxt = {keys.DONE: z(), keys.TERMINATED: z(), keys.QUERY_FAILED: z(), keys.COMPLETED_UNCERTAIN: z(),
           keys.DETECTOR_KIND: z(torch.int64), keys.UNCERTAIN_QUERY_COUNT: z(torch.int64),
           keys.TASK_INDEX: z(torch.int64)}
    for i, row in enumerate(rows):
        for j, step in enumerate(row):
            root[GUIDED][i, j] = step.get("guided", False)
            root[keys.UNCERTAIN_QUERY_COUNT][i, j] = int(step.get("ab_before", False))
            nxt[keys.TASK_INDEX][i, j] = step.get("task", 0)
            if "end" in step:
                kind, ab, outcome = step["end"]
                nxt[keys.DONE][i, j] = True
                nxt[keys.TERMINATED][i, j] = outcome != "timeout"
                nxt[keys.QUERY_FAILED][i, j] = outcome == "failed"
                nxt[keys.COMPLETED_UNCERTAIN][i, j] = outcome == "through"
                nxt[keys.DETECTOR_KIND][i, j] = kind
                nxt[keys.UNCERTAIN_QUERY_COUNT][i, j] = int(ab)
    return TensorDict({**root, "next": TensorDict(nxt, [b, t])}, [b, t])


def test_counts_by_task_and_kind_without_guided_switches():
    p = TaskPriority(3, num_envs=2, temperature=1.0, uniform=0.0, window=1)  # window 1: this batch only
    p.update(_batch([
        # env 0: task 2 Beginner switched; task 2 Expert through; task 1 Beginner without an ab query (not counted)
        [{"task": 2, "end": (BEGINNER, True, "switch")}, {"task": 2}, {"task": 2, "end": (EXPERT, True, "through")},
         {"task": 1, "end": (BEGINNER, False, "switch")}],
        # env 1: a guided move after the reading (left out); then a guided approach before any reading (counted),
        # task 2 Beginner, a timeout (an ab episode that did not switch); a query failure on task 0 (not switched)
        [{"task": 0, "guided": True, "ab_before": True}, {"task": 0, "end": (BEGINNER, True, "switch")},
         {"task": 2, "guided": True, "end": (BEGINNER, True, "timeout")}, {"task": 0, "end": (EXPERT, True, "failed")}],
    ]))
    c = p.counts
    # [task, kind (Expert, Beginner), (ab episodes, switched)]
    assert c[2].tolist() == [[1.0, 0.0], [2.0, 1.0]]
    assert c[0].tolist() == [[1.0, 0.0], [0.0, 0.0]] and c[1].tolist() == [[0.0, 0.0], [0.0, 0.0]]
    # task 2: shares 1/2 (Beginner) and 0/1 (Expert), n = min(1, 2) = 1, shrunk by 1 / (1 + m), m = 5;
    # task 0 has no Beginner episode (n = 0): gap 0, as task 1 without any
    assert p.gap.tolist() == pytest.approx([0.0, 0.0, 0.5 / 6])
    assert torch.allclose(p.weights, priority_weights(p.gap, 1.0, 0.0))
    p.prior_episodes = 0.0  # no shrinking: the raw difference of the shares where both kinds have episodes
    assert p.gap.tolist() == pytest.approx([0.0, 0.0, 0.5])


def test_a_task_whose_beginner_choice_is_unmeasured_keeps_its_full_score():
    """Task 0: many Expert episodes that went through and almost no unguided Beginner one (every Beginner
    reading guided, a long switch): gap ~0, the largest weight. Task 1: the choice follows the reading."""
    p = TaskPriority(2, num_envs=1, temperature=0.5, uniform=0.0)
    p.counts = torch.tensor([[[30.0, 0.0], [0.3, 0.0]], [[30.0, 3.0], [30.0, 27.0]]], dtype=torch.float64)
    assert p.gap.tolist() == pytest.approx([0.0, 0.8 * 30 / 35])
    assert float(p.weights[0]) > 0.9


def test_a_guided_switch_is_remembered_across_batches_and_counts_decay():
    p = TaskPriority(2, num_envs=1, temperature=1.0, uniform=0.0, window=2)  # delta = 1/2 per update
    p.update(_batch([[{"task": 1, "end": (BEGINNER, True, "switch")}, {"task": 1, "guided": True, "ab_before": True}]]))
    assert p.counts[1, 1].tolist() == [1.0, 1.0]
    # the guided episode ends in the next batch: left out; the one after it counts
    p.update(_batch([[{"task": 1, "end": (BEGINNER, True, "switch")},
                      {"task": 1, "end": (BEGINNER, True, "through")}]]))
    assert p.counts[1, 1].tolist() == [0.5 + 1.0, 0.5]  # the first batch's episode at half weight, plus one through
    copy = TaskPriority(2, num_envs=1, temperature=1.0, uniform=0.0, window=2)
    copy.load_state_dict(p.state_dict())
    assert torch.equal(copy.counts, p.counts) and torch.equal(copy.gap, p.gap)
    with pytest.raises(ValueError, match=r"another task subset"):
        TaskPriority(3, num_envs=1, temperature=1.0).load_state_dict(p.state_dict())


def test_a_task_index_outside_the_subset_is_an_error():
    p = TaskPriority(2, num_envs=1, temperature=1.0)
    with pytest.raises(ValueError, match=r"task_index outside 0\.\.1"):
        p.update(_batch([[{"task": -1, "end": (EXPERT, True, "through")}]]))


# -- the sampler and task_index --------------------------------------------------------------------
def test_uniform_draws_are_unchanged_and_weights_steer_them():
    s = make_sampler("grid_subset_8")
    a, b = random.Random(3), random.Random(3)
    assert [s(a) for _ in range(300)] == [b.choice(s.tasks) for _ in range(300)]  # the draws of earlier versions
    rng = random.Random(0)
    s.set_weights([0, 3, 1, 0, 0, 0, 0, 0])
    draws = [s.draw_index(rng) for _ in range(4000)]
    assert set(draws) == {1, 2} and draws.count(1) / len(draws) == pytest.approx(0.75, abs=0.03)
    assert s(rng) in (s.tasks[1], s.tasks[2])
    s.set_weights(None)
    assert len({s.draw_index(rng) for _ in range(400)}) == 8


@pytest.mark.parametrize("weights, message", [
    ([1.0, 1.0], r"2 weights for 4 tasks"),
    ([1.0, -1.0, 0.0, 0.0], r"finite, >= 0 and not all 0"),
    ([0.0, 0.0, 0.0, 0.0], r"not all 0"),
    ([math.nan, 1.0, 1.0, 1.0], r"finite"),
])
def test_bad_weights(weights, message):
    with pytest.raises(ValueError, match=message):
        make_sampler("grid_subset_4").set_weights(weights)


def test_belief_progression_writes_the_task_index():
    env = make_grid_env(6, "ours", 0, task_sampler="grid_subset_4")
    assert env.observation_spec[keys.TASK_INDEX].dtype == torch.int64
    sampler = belief_transform_of(env).task_sampler
    sampler.set_weights([0, 0, 1, 0])
    td = env.reset()
    assert td.get(keys.TASK_INDEX).tolist() == [2] * 6
    formulas = [e.task.formula for e in belief_transform_of(env).episodes]
    assert formulas == [sampler.tasks[2].formula] * 6
    sampler.set_weights(None)
    td = env.reset()
    index = td.get(keys.TASK_INDEX).tolist()
    assert [e.task.formula for e in belief_transform_of(env).episodes] == [sampler.tasks[k].formula for k in index]
    td = env.rand_step(td)
    assert td.get(("next", keys.TASK_INDEX)).tolist() == index  # written on every step, the episode's task
    grid = make_grid_env(2, "ours", 0)
    assert grid.reset().get(keys.TASK_INDEX).tolist() == [-1, -1]  # an open space has no index


# -- config and trainer ----------------------------------------------------------------------------
PRIORITY = {"task_priority_temperature": 0.5}


@pytest.mark.parametrize("data, message", [
    ({"collector": {**SYNC, "task_priority_temperature": 0.0}, "env": {"task_sampler": "grid_subset_4"}},
     r"task_priority_temperature=0\.0: the weights' temperature must be > 0"),
    ({"collector": {**SYNC, **PRIORITY, "task_priority_uniform": 2.0}, "env": {"task_sampler": "grid_subset_4"}},
     r"task_priority_uniform=2\.0"),
    ({"collector": {**SYNC, **PRIORITY, "task_priority_window": 0}, "env": {"task_sampler": "grid_subset_4"}},
     r"task_priority_window=0"),
    ({"collector": {**SYNC, **PRIORITY, "task_priority_start": -1}, "env": {"task_sampler": "grid_subset_4"}},
     r"task_priority_start=-1"),
    ({"collector": {**SYNC, **PRIORITY, "task_priority_prior_episodes": -1.0},
      "env": {"task_sampler": "grid_subset_4"}}, r"task_priority_prior_episodes=-1\.0 must be >= 0"),
    ({"collector": PRIORITY, "env": {"task_sampler": "grid_subset_4"}}, r"needs collector\.async_collection=false"),
    ({"collector": {**SYNC, **PRIORITY}}, r"env\.task_sampler='grid' has an open space: use grid_subset_<n>"),
    ({"collector": {**SYNC, **PRIORITY}, "env": {"task_sampler": "grid_subset_4@1"}}, r"has 1 task: use"),
])
def test_config_task_priority_is_checked(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(data)


def test_the_trainer_applies_saves_and_resumes_the_priority(tmp_path, monkeypatch):
    applied = []
    real_set = TaskSubsetSampler.set_weights
    monkeypatch.setattr(TaskSubsetSampler, "set_weights", lambda self, w: (applied.append(list(w)), real_set(self, w)))
    # each update: one pretend Beginner episode that switched and one Expert episode that went through, task 0
    pretend = torch.tensor([[1.0, 0.0], [1.0, 1.0]], dtype=torch.float64)
    monkeypatch.setattr(TaskPriority, "update", lambda self, batch: self.counts[0].add_(pretend))
    cfg = from_dict({"env": {"num_envs": 8, "task_sampler": "grid_subset_4"},
                     "collector": {**SYNC, **PRIORITY, "task_priority_start": 2048, "task_priority_uniform": 0.0},
                     "logger": {"log_dir": str(tmp_path), "exp_name": "prio", "progress_bar": False}})
    out = train(cfg)
    # start 2048: not at frames 0 and 1024, applied after the 2nd and the 3rd update
    assert len(applied) == 2
    state = load_checkpoint(tmp_path / "prio" / "checkpoint.pt")
    assert state["task_priority"]["counts"][0].tolist() == [[3.0, 0.0], [3.0, 3.0]]
    gap0 = (1.0 - 0.0) * 3 / (3 + 5)  # task 0: shares 1 and 0 on 3 episodes each, m = 5
    assert out["task_priority/gap_0"] == pytest.approx(gap0) and out["task_priority/gap_1"] == 0.0
    weights = [out[f"task_priority/weight_{k}"] for k in range(4)]
    assert weights == pytest.approx(applied[-1]) and sum(weights) == pytest.approx(1.0)
    assert weights[0] < weights[1] == pytest.approx(weights[3])  # the task that reacts gets fewer episodes
    data = {**state["config"], "resume": True, "collector": {**state["config"]["collector"], "total_frames": 4096}}
    train(from_dict(data))
    after = load_checkpoint(tmp_path / "prio" / "checkpoint.pt")
    assert after["task_priority"]["counts"][0].tolist() == [[4.0, 0.0], [4.0, 4.0]]  # resumed from the saved counts
    assert len(applied) == 4  # the resumed run applies at its start (frames 3072 >= 2048) and after its update
