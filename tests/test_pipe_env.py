"""Tests of the piping-inspection env (laqbl_rl.envs.pipe.PipeLTLEnv, laqbl_rl.envs.pipe_scene, make_pipe_env).

They render with ManiSkill3/SAPIEN and need the [pipe] extra and a Vulkan driver (scripts/install_vulkan.sh;
`make test` and .ci/run install both). Nothing here is skipped: without a driver the tests fail with
VulkanDriverError's message naming the fix. One ManiSkill scene serves the whole module (pipe_render.py shares one
scene per process; its start-up, shader compilation included, costs several seconds on lavapipe).
"""

import math
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from laqbl_rl.envs import make_pipe_env, pipe_render, vulkan
from laqbl_rl.envs.grid import AB_CELL, EMPTY
from laqbl_rl.envs.pipe import (
    DOWN,
    EVENT_LAYOUT,
    EVENTS,
    GAUGE_CELL,
    GRID_COLS,
    GRID_ROWS,
    LEFT,
    RIGHT,
    START_CELL,
    STAY,
    UP,
    PipeLTLEnv,
    VulkanDriverError,
    render_cell_table,
)
from laqbl_rl.keys import ACTION, DONE, LABELS, OBSERVATION, STEP_COUNT, TERMINATED, TRUNCATED

N_CELLS = GRID_ROWS * GRID_COLS
GAUGE_FLAT = GAUGE_CELL[0] * GRID_COLS + GAUGE_CELL[1]


@pytest.fixture(scope="module")
def table():
    """uint8 [2, 24, 3, 60, 80]: every cell's image, gauge normal / abnormal (renders the shared scene once)."""
    return render_cell_table()


@pytest.fixture(scope="module")
def scene(table):
    return next(iter(pipe_render._SHARED_SCENES.values()))


class Driver:
    def __init__(self, env):
        self.env = env
        self.td = env.reset()

    def step(self, actions):
        if isinstance(actions, int):
            actions = [actions] * self.env.num_envs
        td = self.td.clone()
        td.set(ACTION, torch.as_tensor(actions, dtype=torch.int64))
        out = self.env.step(td)
        self.td = step_mdp(out)
        return out["next"]


def _expected_labels(env):
    labels = torch.zeros(env.num_envs, len(env.propositions), dtype=torch.bool)
    for i, (r, c) in enumerate(env.agent_pos.tolist()):
        code = int(env.event_map[i, r, c])
        if code >= 0:
            labels[i, code] = True
        elif code <= AB_CELL:
            labels[i, int(env.group_truth[i, -2 - code])] = True
    return labels


def _snake():
    """Actions from the start cell that visit all 24 cells (up to the top-left corner, then row by row)."""
    acts = [UP] * START_CELL[0] + [LEFT] * START_CELL[1]
    for r in range(GRID_ROWS):
        acts += [RIGHT if r % 2 == 0 else LEFT] * (GRID_COLS - 1)
        if r < GRID_ROWS - 1:
            acts.append(DOWN)
    return acts


# -- layout and interface ---------------------------------------------------------------------------------
def test_class_attributes_and_layout():
    props = PipeLTLEnv.propositions
    assert len(props) == 12 and props[:2] == ("normal", "abnormal") and props[2:] == EVENTS
    assert PipeLTLEnv.uncertain_groups == (("normal", "abnormal"),)
    assert PipeLTLEnv.toroidal is False
    assert len(EVENT_LAYOUT) == 10 and set(EVENT_LAYOUT) == set(EVENTS)
    cells = list(EVENT_LAYOUT.values()) + [GAUGE_CELL]
    assert len(set(cells)) == 11 and all(0 <= r < GRID_ROWS and 0 <= c < GRID_COLS for r, c in cells)
    assert START_CELL not in cells


def test_event_map_matches_layout(table):
    env = PipeLTLEnv(num_envs=3, seed=0, render="cache")
    assert env.event_map.shape == (3, GRID_ROWS, GRID_COLS) and env.event_map.dtype == torch.int64
    for i in range(3):
        m = env.event_map[i]
        for name, (r, c) in EVENT_LAYOUT.items():
            assert m[r, c] == env.propositions.index(name)
        assert m[GAUGE_CELL] == AB_CELL
        assert (m == EMPTY).sum() == N_CELLS - 11
        assert sorted(m[m >= 0].tolist()) == list(range(2, 12))
    td = env.reset()
    assert torch.equal(env.agent_pos, torch.tensor([START_CELL] * 3))
    assert not td[LABELS].any()  # the start cell is empty
    assert td[OBSERVATION].dtype == torch.uint8 and td[OBSERVATION].shape == (3, 3, 60, 80)
    assert (td[STEP_COUNT] == 0).all()


@pytest.mark.parametrize("num_envs", [1, 2])
@pytest.mark.parametrize("render", ["cache", "live"])
def test_check_env_specs_base(table, num_envs, render):
    env = PipeLTLEnv(num_envs=num_envs, seed=1, render=render)
    check_env_specs(env)
    assert env.full_observation_spec[OBSERVATION].shape == (num_envs, 3, 60, 80)
    assert env.full_observation_spec[OBSERVATION].dtype == torch.uint8
    assert env.full_observation_spec[LABELS].shape == (num_envs, 12)
    assert env.full_action_spec[ACTION].space.n == 5


@pytest.mark.parametrize("num_envs", [1, 2])
@pytest.mark.parametrize("method", ["ours", "ltl2action", "regular_query", "query_action"])
def test_check_env_specs_full_stack(table, num_envs, method):
    env = make_pipe_env(num_envs, method, seed=2, render="cache")
    check_env_specs(env)
    assert env.base_env.propositions == PipeLTLEnv.propositions


def test_check_env_specs_full_stack_live(table):
    check_env_specs(make_pipe_env(2, "ours", seed=3, render="live"))


# -- dynamics ----------------------------------------------------------------------------------------------
def test_moves_and_walls(table):
    env = PipeLTLEnv(num_envs=5, seed=0, max_steps=1000, render="cache")
    d = Driver(env)
    r0, c0 = START_CELL
    d.step([UP, RIGHT, DOWN, LEFT, STAY])
    assert env.agent_pos.tolist() == [[r0 - 1, c0], [r0, c0 + 1], [r0 + 1, c0], [r0, c0 - 1], [r0, c0]]
    for _ in range(8):  # push against each wall: a move off the grid stays
        d.step([UP, RIGHT, DOWN, LEFT, STAY])
    assert env.agent_pos.tolist() == [[0, c0], [r0, GRID_COLS - 1], [GRID_ROWS - 1, c0], [r0, 0], [r0, c0]]
    nxt = d.step([UP, RIGHT, DOWN, LEFT, STAY])
    assert env.agent_pos.tolist() == [[0, c0], [r0, GRID_COLS - 1], [GRID_ROWS - 1, c0], [r0, 0], [r0, c0]]
    assert (nxt[STEP_COUNT] == 10).all()


def test_labels_and_images_on_random_walk(table):
    env = PipeLTLEnv(num_envs=16, seed=5, max_steps=40, render="cache")
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    seen = torch.zeros(12, dtype=torch.bool)
    for _ in range(200):
        td.set(ACTION, torch.randint(0, 5, (env.num_envs,), generator=g))
        td, td_next = env.step_and_maybe_reset(td)
        nxt = td["next"]
        assert (nxt[LABELS].sum(-1) <= 1).all()
        seen |= nxt[LABELS].any(0)
        if not nxt[DONE].any():
            assert torch.equal(nxt[LABELS], _expected_labels(env))
            cells = env.agent_pos[:, 0] * GRID_COLS + env.agent_pos[:, 1]
            assert torch.equal(nxt[OBSERVATION], table[env.gauge_abnormal.long(), cells])
        td = td_next
    assert seen.all()  # all 10 events and both gauge readings occurred


def test_truncation_and_reset(table):
    env = PipeLTLEnv(num_envs=2, seed=0, max_steps=5, render="cache")
    d = Driver(env)
    for k in range(5):
        nxt = d.step(RIGHT)
        assert bool(nxt[DONE].all()) == (k == 4)
    assert nxt[TRUNCATED].all() and not nxt[TERMINATED].any()
    env.reset()
    assert torch.equal(env.agent_pos, torch.tensor([START_CELL] * 2))


def test_partial_step_and_reset(table):
    env = PipeLTLEnv(num_envs=3, seed=0, render="live")
    td = env.reset()
    obs0 = td[OBSERVATION].clone()
    td.set(ACTION, torch.tensor([RIGHT, RIGHT, RIGHT]))
    td.set("_step", torch.tensor([[True], [False], [True]]))
    out = env.step(td)["next"]
    r0, c0 = START_CELL
    assert env.agent_pos.tolist() == [[r0, c0 + 1], [r0, c0], [r0, c0 + 1]]
    assert out[STEP_COUNT].view(-1).tolist() == [1, 0, 1]
    assert torch.equal(out[OBSERVATION][1], obs0[1]) and not torch.equal(out[OBSERVATION][0], obs0[0])
    td = out.clone()
    td.set("_reset", torch.tensor([[False], [False], [True]]))
    reset = env.reset(td)
    assert env.agent_pos.tolist() == [[r0, c0 + 1], [r0, c0], [r0, c0]]
    assert torch.equal(reset[OBSERVATION][0], out[OBSERVATION][0])
    assert torch.equal(reset[OBSERVATION][2], obs0[2])


def test_gauge_reading_is_fair_and_fixed_within_episode(table):
    env = PipeLTLEnv(num_envs=500, seed=7, render="cache")
    draws = []
    for _ in range(4):
        env.reset()
        draws.append(env.gauge_abnormal.float().mean().item())
    assert abs(float(np.mean(draws)) - 0.5) < 0.04
    d = Driver(env)  # resets
    truth = env.group_truth.clone()
    for a in (UP, RIGHT, LEFT, DOWN):
        d.step(a)
    assert torch.equal(env.group_truth, truth)


def test_same_seed_same_draws(table):
    a, b = PipeLTLEnv(num_envs=8, seed=3, render="cache"), PipeLTLEnv(num_envs=8, seed=3, render="cache")
    a.reset(), b.reset()
    assert torch.equal(a.group_truth, b.group_truth)


@pytest.mark.parametrize("kwargs,exc", [
    ({"num_envs": 0}, ValueError), ({"render": "fast"}, ValueError), ({"num_workers": -1}, ValueError),
    ({"max_steps": 0}, ValueError), ({"seed": 1.5}, TypeError),
])
def test_bad_arguments_raise(kwargs, exc):
    with pytest.raises(exc):
        PipeLTLEnv(**kwargs)


def test_make_pipe_env_rejects_new_maps():
    with pytest.raises(ValueError, match="fixed"):
        make_pipe_env(1, render="cache", new_map_each_episode=True)


# -- images ------------------------------------------------------------------------------------------------
def test_images_of_different_cells_differ(table):
    for g in range(2):
        flat = table[g].reshape(N_CELLS, -1)
        for i in range(N_CELLS):
            for j in range(i + 1, N_CELLS):
                assert not torch.equal(flat[i], flat[j]), f"cells {divmod(i, GRID_COLS)} and {divmod(j, GRID_COLS)}"
    # and not by a few pixels: the mean absolute difference of neighbouring cells is large
    imgs = table[0].float()
    for i in range(N_CELLS - 1):
        assert (imgs[i] - imgs[i + 1]).abs().mean() > 5


def test_gauge_normal_and_abnormal_differ_at_the_gauge_cell(table):
    diff = (table[0].int() - table[1].int()).abs()  # [24, 3, 60, 80]
    changed = (diff.amax(1) > 30).flatten(1).sum(1)  # pixels that changed clearly, per cell
    assert changed[GAUGE_FLAT] > 60  # the needle swung by 155 degrees
    others = [i for i in range(N_CELLS) if i != GAUGE_FLAT]
    assert (diff[others] == 0).all()  # the needle is out of sight of every other cell


def test_cached_images_equal_live_images(table):
    """render="cache" is exact: images along a path over all cells, with both gauge readings, are equal."""
    live = PipeLTLEnv(num_envs=4, seed=11, max_steps=1000, render="live")
    cache = PipeLTLEnv(num_envs=4, seed=11, max_steps=1000, render="cache")
    dl, dc = Driver(live), Driver(cache)
    assert torch.equal(live.group_truth, cache.group_truth)
    assert live.gauge_abnormal.any() and not live.gauge_abnormal.all()  # seed 11 draws both readings
    assert torch.equal(dl.td[OBSERVATION], dc.td[OBSERVATION])
    acts = _snake()
    for k, a in enumerate(acts):
        per_env = [a, a, acts[(k + 7) % len(acts)], STAY]
        nl, nc = dl.step(per_env), dc.step(per_env)
        assert torch.equal(live.agent_pos, cache.agent_pos)
        assert torch.equal(nl[OBSERVATION], nc[OBSERVATION]), f"step {k}"
    assert live.agent_pos[0].tolist() == [GRID_ROWS - 1, 0]  # the snake ended in the last cell: all visited


def test_scene_renders_every_cell_as_the_table(scene, table):
    for g in (1, 0):
        scene.set_gauge(bool(g))
        imgs = scene.render_all_cells()  # [4, 6, 60, 80, 3]
        got = torch.from_numpy(imgs).reshape(N_CELLS, 60, 80, 3).permute(0, 3, 1, 2)
        assert torch.equal(got, table[g])


def test_hidden_robot_gives_identical_images(scene):
    for cell in ((0, 0), GAUGE_CELL, (3, 5)):
        scene.move_to_cell(*cell)
        hidden = scene.render_hand_camera()
        shown = scene.render_hand_camera(hide_robot=False)
        assert np.array_equal(hidden, shown)


def test_ik_solutions_within_limits_and_accurate(scene):
    lims = scene._art.get_qlimits()
    q = scene.cell_qpos.reshape(-1, 9)
    assert (q >= lims[:, 0] - 1e-5).all() and (q <= lims[:, 1] + 1e-5).all()
    assert scene.ik_error_m < 1e-3
    from laqbl_rl.envs.pipe_scene import cell_target

    tcp = scene.agent.robot.links_map["panda_hand_tcp"]
    for r, c in ((0, 0), (3, 5), (1, 2)):
        scene.move_to_cell(r, c)
        p = tcp.pose.p.reshape(-1, 3)[0].numpy()
        assert np.abs(p - np.asarray(cell_target(r, c))).max() < 1e-3


def test_registered_with_gymnasium(scene):
    from laqbl_rl.envs.pipe_scene import ENV_ID, PipeInspectionEnv

    assert ENV_ID == "laqbl/PipeInspection-v0" and ENV_ID in gym.registry
    assert isinstance(scene, PipeInspectionEnv)
    assert scene.backend.sim_backend == "physx_cpu"


def test_worker_processes_render_the_same_images(table):
    env = PipeLTLEnv(num_envs=3, seed=4, render="live", num_workers=2)
    try:
        procs = list(env._renderer.procs)
        assert len(procs) == 2 and all(p.is_alive() for p in procs)
        d = Driver(env)
        for a in (UP, UP, LEFT, DOWN, RIGHT, RIGHT, RIGHT):
            nxt = d.step(a)
            cells = env.agent_pos[:, 0] * GRID_COLS + env.agent_pos[:, 1]
            assert torch.equal(nxt[OBSERVATION], table[env.gauge_abnormal.long(), cells])
    finally:
        env.close()
    assert all(not p.is_alive() for p in procs)


# -- scripted policies on the pipe stack ----------------------------------------------------------------------
def test_reactive_policy_is_reactive(table):
    from laqbl_rl.evaluate import evaluate
    from laqbl_rl.policies.scripted import ScriptedPolicy

    env = make_pipe_env(20, "ours", seed=10_000, render="cache", query_failure_prob=0.0)
    s = evaluate(env, ScriptedPolicy(env, "reactive"), 200)
    assert s["reactivity_accuracy"] == 1.0
    assert 1.165 - 4 * 0.28 / math.sqrt(200) < s["return_mean"] < 1.165 + 4 * 0.28 / math.sqrt(200)
    assert s["empty_query_rate"] == 0.0


# -- the Vulkan driver check -------------------------------------------------------------------------------
@pytest.mark.parametrize("sapien_error", [
    "vk::createInstanceUnique: ErrorIncompatibleDriver",
    "vk::PhysicalDevice::createDeviceUnique: ErrorFeatureNotPresent",
])
@pytest.mark.parametrize("render", ["live", "cache"])
def test_missing_driver_raises_clear_error(monkeypatch, sapien_error, render):
    def broken(device):
        raise RuntimeError(sapien_error)

    monkeypatch.setattr(vulkan, "_probe_render_system", broken)
    monkeypatch.setattr(vulkan, "_vulkan_ok", set())
    monkeypatch.setattr(pipe_render, "_SHARED_SCENES", {})
    monkeypatch.setattr(pipe_render, "_CELL_TABLES", {})
    monkeypatch.setattr(vulkan, "vulkaninfo_summary", lambda: "")
    with pytest.raises(VulkanDriverError) as info:
        PipeLTLEnv(num_envs=1, render=render)
    msg = str(info.value)
    assert sapien_error in msg
    assert "apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1" in msg
    assert "scripts/install_vulkan.sh" in msg


def test_other_render_errors_are_not_disguised(monkeypatch):
    monkeypatch.setattr(vulkan, "_probe_render_system", lambda device: (_ for _ in ()).throw(RuntimeError("boom")))
    monkeypatch.setattr(vulkan, "_vulkan_ok", set())
    with pytest.raises(RuntimeError, match="boom") as info:
        vulkan.check_vulkan()
    assert not isinstance(info.value, VulkanDriverError)


def test_missing_driver_in_a_worker_process(monkeypatch):
    """A real failure: the spawned worker sees no Vulkan ICD and its error reaches the parent, translated."""
    monkeypatch.setenv("VK_ICD_FILENAMES", "/nonexistent/vk_icd.json")
    monkeypatch.setenv("VK_DRIVER_FILES", "/nonexistent/vk_icd.json")
    monkeypatch.setattr(vulkan, "_vulkan_ok", {"cpu"})  # the parent's own check passed earlier
    with pytest.raises(VulkanDriverError, match="bookworm-backports"):
        PipeLTLEnv(num_envs=2, render="live", num_workers=1)


def test_importing_envs_does_not_import_mani_skill():
    code = ("import sys, laqbl_rl.envs\nfrom laqbl_rl.envs import make_pipe_env, PipeLTLEnv\n"
            "assert 'mani_skill' not in sys.modules and 'sapien' not in sys.modules, 'eager import'\n")
    env = {k: v for k, v in os.environ.items()}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=300)
