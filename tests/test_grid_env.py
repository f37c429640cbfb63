"""Tests of the base grid environment (laqbl_rl.envs.grid.GridLTLEnv)."""

from collections import deque

import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from laqbl_rl.envs import GridLTLEnv
from laqbl_rl.envs.grid import AB_CELL, CENTRE, DOWN, EMPTY, GRID_SIZE, LEFT, RIGHT, STAY, UP
from laqbl_rl.keys import (
    ACTION,
    DONE,
    LABELS,
    OBSERVATION,
    REWARD,
    STEP_COUNT,
    TERMINATED,
    TRUNCATED,
)

S = GRID_SIZE
A, B_ = 0, 1  # proposition indices of a and b


class Driver:
    """Steps an env from the last output td (reset -> step -> step_mdp -> step ...)."""

    def __init__(self, env):
        self.env = env
        self.td = None

    def reset(self):
        self.td = self.env.reset()
        return self.td

    def step(self, actions):
        """One env.step with the given actions ([B] ints or one int for all); returns the 'next' td."""
        if isinstance(actions, int):
            actions = [actions] * self.env.num_envs
        td = self.td.clone()
        td.set(ACTION, torch.as_tensor(actions, dtype=torch.int64))
        out = self.env.step(td)
        self.td = step_mdp(out)
        return out["next"]


def _expected_labels(env):
    """Labels computed independently from event_map, group_truth and agent_pos (Python loop)."""
    labels = torch.zeros(env.num_envs, len(env.propositions), dtype=torch.bool)
    for i, (r, c) in enumerate(env.agent_pos.tolist()):
        code = int(env.event_map[i, r, c])
        if code >= 0:
            labels[i, code] = True
        elif code <= AB_CELL:
            labels[i, int(env.group_truth[i, -2 - code])] = True
    return labels


def _bfs_all_reachable(grid):
    """Independent check of LTL2Action's rule on a 7x7 torus: expand only from empty cells."""
    seen = {(CENTRE, CENTRE)}
    queue = deque(seen)
    while queue:
        r, c = queue.popleft()
        if grid[r][c] != EMPTY:
            continue  # an event cell is reached but not passed through
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            nxt = ((r + dr) % S, (c + dc) % S)
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return len(seen) == S * S


def _path(src, dst):
    """Actions moving from src to dst: rows first, then columns (shortest way round the torus)."""
    acts = []
    for axis, (pos, neg) in enumerate(((DOWN, UP), (RIGHT, LEFT))):
        d = (dst[axis] - src[axis]) % S
        acts += [pos] * d if d <= S // 2 else [neg] * (S - d)
    return acts


# -- specs ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("num_envs", [1, 64])
@pytest.mark.parametrize("new_map", [False, True])
def test_check_env_specs(num_envs, new_map):
    env = GridLTLEnv(num_envs=num_envs, seed=3, new_map_each_episode=new_map)
    check_env_specs(env)
    assert env.batch_size == torch.Size([num_envs])
    assert env.full_observation_spec[OBSERVATION].shape == (num_envs, 13, 7, 7)
    assert env.full_observation_spec[LABELS].dtype == torch.bool
    assert env.full_action_spec[ACTION].space.n == 5
    assert set(env.full_done_spec.keys()) == {DONE, TERMINATED, TRUNCATED}
    for key in (DONE, TERMINATED, TRUNCATED):
        assert env.full_done_spec[key].shape == (num_envs, 1)
    assert env.full_reward_spec[REWARD].shape == (num_envs, 1)


def test_reset_output():
    env = GridLTLEnv(num_envs=8, seed=1)
    d = Driver(env)
    td = d.reset()
    assert td[OBSERVATION].dtype == torch.float32 and td[OBSERVATION].shape == (8, 13, 7, 7)
    assert td[STEP_COUNT].dtype == torch.int64 and (td[STEP_COUNT] == 0).all()
    assert (env.agent_pos == CENTRE).all()
    assert (env.event_map[:, CENTRE, CENTRE] == EMPTY).all()
    assert not td[LABELS].any()  # the start cell is empty
    assert not td[DONE].any() and not td[TRUNCATED].any() and not td[TERMINATED].any()


# -- moves ------------------------------------------------------------------------------------------
def test_each_action_moves_as_documented():
    env = GridLTLEnv(num_envs=5, seed=0)
    d = Driver(env)
    d.reset()
    nxt = d.step([UP, RIGHT, DOWN, LEFT, STAY])
    expected = torch.tensor([[2, 3], [3, 4], [4, 3], [3, 2], [3, 3]])
    assert torch.equal(env.agent_pos, expected)
    agent = nxt[OBSERVATION][:, 12]
    for i, (r, c) in enumerate(expected.tolist()):
        assert agent[i, r, c] == 1 and agent[i].sum() == 1


def test_toroidal_wrap():
    env = GridLTLEnv(num_envs=2, seed=0, max_steps=1000)
    d = Driver(env)
    d.reset()
    for _ in range(3):
        d.step([UP, LEFT])
    assert torch.equal(env.agent_pos, torch.tensor([[0, 3], [3, 0]]))
    d.step([UP, LEFT])  # off the top / left edge
    assert torch.equal(env.agent_pos, torch.tensor([[6, 3], [3, 6]]))
    d.step([DOWN, RIGHT])  # and back over the bottom / right edge
    assert torch.equal(env.agent_pos, torch.tensor([[0, 3], [3, 0]]))
    for _ in range(7):  # a full lap returns to the same cell
        d.step([RIGHT, DOWN])
    assert torch.equal(env.agent_pos, torch.tensor([[0, 3], [3, 0]]))


def test_stay_stays_and_counts():
    env = GridLTLEnv(num_envs=3, seed=0, max_steps=1000)
    d = Driver(env)
    d.reset()
    d.step([UP, RIGHT, DOWN])
    before = env.agent_pos.clone()
    for k in range(10):
        nxt = d.step(STAY)
        assert torch.equal(env.agent_pos, before)
        assert (nxt[STEP_COUNT] == k + 2).all()


def test_partial_step_mask():
    """A '_step' mask (written by rollout(break_when_any_done=False)) leaves unmasked envs untouched."""
    env = GridLTLEnv(num_envs=3, seed=0)
    td = env.reset()
    td.set(ACTION, torch.tensor([RIGHT, RIGHT, RIGHT]))
    td.set("_step", torch.tensor([[True], [False], [True]]))
    out = env.step(td)
    assert torch.equal(env.agent_pos, torch.tensor([[3, 4], [3, 3], [3, 4]]))
    assert out["next", STEP_COUNT].view(-1).tolist() == [1, 0, 1]


# -- labels -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("new_map", [False, True])
def test_labels_match_event_map_on_random_walk(new_map):
    env = GridLTLEnv(num_envs=32, seed=5, max_steps=50, new_map_each_episode=new_map)
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    seen_events = torch.zeros(len(env.propositions), dtype=torch.bool)
    for _ in range(300):
        td.set(ACTION, torch.randint(0, 5, (env.num_envs,), generator=g))
        td, td_next = env.step_and_maybe_reset(td)
        labels = td["next", LABELS]
        # the labels of the step are those of the cell reached, before any auto-reset
        assert (labels.sum(-1) <= 1).all()
        seen_events |= labels.any(0)
        if not td["next", DONE].any():
            assert torch.equal(labels, _expected_labels(env))
        td = td_next
    assert seen_events.all()  # all 12 propositions occurred (a and b via the ab cells)


def test_ab_cells_give_a_or_b_consistently_within_an_episode():
    env = GridLTLEnv(num_envs=512, seed=11, max_steps=200)
    d = Driver(env)
    d.reset()
    cells = [tuple(rc) for rc in (env.event_map[0] == AB_CELL).nonzero().tolist()]
    assert len(cells) == 2
    (c1, c2) = cells
    per_cell = []
    pos = (CENTRE, CENTRE)
    for target in (c1, c2):
        for act in _path(pos, target):
            nxt = d.step(act)
        pos = target
        assert torch.equal(env.agent_pos[0], torch.tensor(target))
        labels = nxt[LABELS]
        assert (labels.sum(-1) == 1).all()
        assert not labels[:, 2:].any()  # only a or b at an ab cell
        per_cell.append(labels[:, B_].clone())
    assert torch.equal(per_cell[0], per_cell[1])  # both ab cells agree within the episode
    assert torch.equal(per_cell[0], env.group_truth[:, 0] == B_)
    frac_b = per_cell[0].float().mean().item()
    assert 0.4 < frac_b < 0.6, frac_b  # 512 fair coins: sd ~0.022
    # a reset draws the truth afresh (not the same assignment again)
    old = env.group_truth.clone()
    d.reset()
    assert not torch.equal(old, env.group_truth)
    assert 0.4 < (env.group_truth[:, 0] == B_).float().mean().item() < 0.6


# -- observation ------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_observation_channels(seed):
    env = GridLTLEnv(num_envs=16, seed=seed, new_map_each_episode=True)
    d = Driver(env)
    td = d.reset()
    for _ in range(3):
        nxt = d.step(RIGHT)
    for obs_td in (td, nxt):
        obs = obs_td[OBSERVATION]
        assert set(obs.unique().tolist()) <= {0.0, 1.0}
        events = obs[:, :12]
        counts = events.flatten(2).sum(-1)  # [B, 12]
        assert (counts[:, 2:] == 1).all()  # c..l: exactly one cell each
        assert (counts[:, :2] == 2).all()  # a and b: the two ab cells
        assert torch.equal(events[:, A], events[:, B_])
        ab = env.event_map == AB_CELL
        assert torch.equal(events[:, A].bool(), ab)
        for p in range(2, 12):
            assert torch.equal(events[:, p].bool(), env.event_map == p)
        per_cell = events.sum(1)
        assert torch.equal(per_cell, torch.where(ab, 2.0, (env.event_map >= 0).float()))
        assert (events[:, :, CENTRE, CENTRE] == 0).all()
    agent = nxt[OBSERVATION][:, 12]
    assert (agent.flatten(1).sum(-1) == 1).all()
    rows, cols = env.agent_pos[:, 0], env.agent_pos[:, 1]
    assert (agent[torch.arange(env.num_envs), rows, cols] == 1).all()


def test_fixed_map_shared_by_all_envs_and_kept_across_resets():
    env = GridLTLEnv(num_envs=8, seed=4)
    d = Driver(env)
    first = env.event_map.clone()
    assert (first == first[0]).all()
    for _ in range(3):
        d.reset()
        for _ in range(5):
            d.step(DOWN)
    assert torch.equal(env.event_map, first)
    counts = [(first[0] == p).sum().item() for p in range(2, 12)]
    assert counts == [1] * 10 and (first[0] == AB_CELL).sum() == 2 and (first[0] == EMPTY).sum() == 37


# -- map generation rule ----------------------------------------------------------------------------
def test_generated_maps_satisfy_reachability_rule():
    env = GridLTLEnv(num_envs=128, seed=7, new_map_each_episode=True)
    d = Driver(env)
    maps = []
    for _ in range(8):
        d.reset()
        maps.append(env.event_map.clone())
    maps = torch.cat(maps)
    assert maps.unique(dim=0).shape[0] > 1000  # ~1024 distinct maps checked
    for grid in maps.tolist():
        assert _bfs_all_reachable(grid)


def test_map_validity_check_agrees_with_independent_bfs():
    """The env's vectorised flood fill rejects exactly the maps the plain BFS rejects."""
    g = torch.Generator().manual_seed(0)
    env = GridLTLEnv(num_envs=1)
    n = 600
    # dense random maps so that many are invalid
    maps = torch.where(torch.rand(n, S, S, generator=g) < 0.35, 5, EMPTY)
    maps[:, CENTRE, CENTRE] = EMPTY
    # a hand-made invalid map: an empty pocket closed in by events, otherwise open
    pocket = torch.full((S, S), EMPTY)
    for r, c in ((0, 1), (1, 0), (1, 2), (2, 1)):
        pocket[r, c] = 2
    maps = torch.cat([maps, pocket[None]])
    got = env._valid_maps(maps).tolist()
    want = [_bfs_all_reachable(m) for m in maps.tolist()]
    assert got == want
    assert not got[-1]
    assert 0 < sum(want) < len(want)  # both kinds were tested


# -- episode length ---------------------------------------------------------------------------------
def test_truncation_at_max_steps():
    env = GridLTLEnv(num_envs=4, seed=0, max_steps=5)
    d = Driver(env)
    d.reset()
    for k in range(1, 6):
        nxt = d.step([UP, DOWN, STAY, LEFT])
        assert (nxt[STEP_COUNT] == k).all()
        assert (nxt[DONE] == (k == 5)).all() and (nxt[TRUNCATED] == (k == 5)).all()
        assert not nxt[TERMINATED].any()
        assert nxt[REWARD].dtype == torch.float32 and (nxt[REWARD] == 0).all()


def test_default_episode_length_is_200():
    env = GridLTLEnv(num_envs=2, seed=0)
    assert env.max_steps == 200
    roll = env.rollout(250, break_when_any_done=True)
    assert roll.shape == (2, 200)
    assert roll["next", TRUNCATED][:, -1].all() and not roll["next", DONE][:, :-1].any()


def test_rollout_auto_resets_after_truncation():
    env = GridLTLEnv(num_envs=3, seed=0, max_steps=3)
    roll = env.rollout(8, break_when_any_done=False)
    assert roll[STEP_COUNT].squeeze(-1).tolist() == [[0, 1, 2, 0, 1, 2, 0, 1]] * 3
    assert roll["next", DONE].squeeze(-1).tolist() == [[False, False, True] * 2 + [False, False]] * 3
    # the observation after each auto-reset has the agent back at the centre
    starts = roll[OBSERVATION][:, [0, 3, 6], 12, CENTRE, CENTRE]
    assert (starts == 1).all()


# -- partial reset ----------------------------------------------------------------------------------
@pytest.mark.parametrize("new_map", [False, True])
def test_partial_reset_resets_only_masked_envs(new_map):
    env = GridLTLEnv(num_envs=4, seed=2, new_map_each_episode=new_map)
    d = Driver(env)
    d.reset()
    d.step([UP, RIGHT, DOWN, LEFT])
    nxt = d.step([UP, RIGHT, DOWN, LEFT])
    pos, maps, truth = env.agent_pos.clone(), env.event_map.clone(), env.group_truth.clone()
    td = d.td
    mask = torch.tensor([[True], [False], [True], [False]])
    td.set("_reset", mask)
    out = env.reset(td)
    keep = [1, 3]
    reset = [0, 2]
    assert torch.equal(env.agent_pos[reset], torch.full((2, 2), CENTRE))
    assert torch.equal(env.agent_pos[keep], pos[keep])
    assert out[STEP_COUNT].view(-1).tolist() == [0, 2, 0, 2]
    assert torch.equal(out[OBSERVATION][keep], nxt[OBSERVATION][keep])
    assert (out[OBSERVATION][reset, 12, CENTRE, CENTRE] == 1).all()
    assert torch.equal(env.event_map[keep], maps[keep])
    assert torch.equal(env.group_truth[keep], truth[keep])
    if new_map:
        for i in reset:
            assert not torch.equal(env.event_map[i], maps[i])
    else:
        assert torch.equal(env.event_map, maps)
    # the env goes on from this mixed state
    nxt2 = d.step(STAY)
    assert nxt2[STEP_COUNT].view(-1).tolist() == [1, 3, 1, 3]


# -- seeding ----------------------------------------------------------------------------------------
def test_same_seed_same_map_and_draws():
    def trace(env):
        env.reset()
        out = [env.event_map.clone(), env.group_truth.clone()]
        for _ in range(4):
            env.reset()
            out += [env.event_map.clone(), env.group_truth.clone()]
        return out

    for new_map in (False, True):
        t1 = trace(GridLTLEnv(num_envs=16, seed=123, new_map_each_episode=new_map))
        t2 = trace(GridLTLEnv(num_envs=16, seed=123, new_map_each_episode=new_map))
        assert all(torch.equal(x, y) for x, y in zip(t1, t2))
    # set_seed on an existing env reproduces a fresh env with that seed
    env = GridLTLEnv(num_envs=2, seed=0)
    env.set_seed(99)
    assert torch.equal(env.event_map, GridLTLEnv(num_envs=2, seed=99).event_map)


def test_different_seeds_different_maps():
    maps = [GridLTLEnv(num_envs=1, seed=s).event_map[0] for s in range(6)]
    for i in range(len(maps)):
        for j in range(i + 1, len(maps)):
            assert not torch.equal(maps[i], maps[j]), (i, j)


def test_new_map_each_episode_draws_different_maps():
    env = GridLTLEnv(num_envs=8, seed=0, new_map_each_episode=True)
    d = Driver(env)
    d.reset()
    first = env.event_map.clone()
    assert first.unique(dim=0).shape[0] == 8  # the envs do not share a map
    d.reset()
    second = env.event_map.clone()
    assert all(not torch.equal(first[i], second[i]) for i in range(8))
    # the fixed-map default does not
    fixed = GridLTLEnv(num_envs=8, seed=0)
    m = fixed.event_map.clone()
    fixed.reset()
    assert torch.equal(m, fixed.event_map)


# -- arguments --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, exc",
    [
        ({"num_envs": 0}, ValueError),
        ({"num_envs": -3}, ValueError),
        ({"num_envs": 2.0}, ValueError),
        ({"num_envs": True}, ValueError),
        ({"max_steps": 0}, ValueError),
        ({"max_steps": -1}, ValueError),
        ({"seed": "0"}, TypeError),
        ({"new_map_each_episode": 1}, TypeError),
    ],
)
def test_bad_arguments_raise(kwargs, exc):
    with pytest.raises(exc):
        GridLTLEnv(**kwargs)


def test_class_attributes():
    assert GridLTLEnv.propositions == tuple("abcdefghijkl")
    assert GridLTLEnv.uncertain_groups == (("a", "b"),)


def test_random_start_draws_empty_cells_and_default_keeps_the_centre():
    """random_start=True: every reset puts the agent on an empty cell of its map, on many different cells
    (the labels at reset are all false); the default starts at the centre."""
    from laqbl_rl.envs.grid import CENTRE, EMPTY, GRID_SIZE, GridLTLEnv

    env = GridLTLEnv(num_envs=64, seed=3, random_start=True)
    cells = set()
    for _ in range(4):
        td = env.reset()
        cell = env._cell
        flat = env.event_map.reshape(64, -1)
        assert (flat.gather(1, cell.unsqueeze(1)) == EMPTY).all()
        assert not td.get("labels").any()
        agent = td.get("observation")[:, -1].reshape(64, -1)
        assert torch.equal(agent.argmax(1), cell)
        cells.update(cell.tolist())
    assert len(cells) > 10
    fixed = GridLTLEnv(num_envs=8, seed=3)
    fixed.reset()
    assert (fixed._cell == CENTRE * GRID_SIZE + CENTRE).all()
    with pytest.raises(TypeError, match="random_start must be a bool"):
        GridLTLEnv(num_envs=1, random_start="yes")


def test_beside_uncertain_cells_are_the_empty_4_neighbours_of_ab_cells_on_the_torus():
    from laqbl_rl.envs.grid import AB_CELL, EMPTY, beside_uncertain_cells

    m = torch.full((1, 7, 7), EMPTY, dtype=torch.int64)
    m[0, 0, 0] = AB_CELL  # its neighbours wrap: (6, 0), (1, 0), (0, 6), (0, 1)
    m[0, 1, 0] = 5  # an event cell beside it is not a start cell
    m[0, 4, 4] = AB_CELL
    got = {tuple(x) for x in beside_uncertain_cells(m)[0].nonzero().tolist()}
    assert got == {(6, 0), (0, 6), (0, 1), (3, 4), (5, 4), (4, 3), (4, 5)}


def test_near_uncertain_start_puts_that_share_of_the_episodes_beside_an_ab_cell():
    """near_uncertain_start=1: every reset is on an empty cell beside an ab cell (labels false), over many
    maps and both ab cells' neighbours; 0.5: about half the episodes, the others at the centre; bad values are
    refused at the door."""
    from laqbl_rl.envs.grid import CENTRE, GRID_SIZE, GridLTLEnv, beside_uncertain_cells

    env = GridLTLEnv(num_envs=64, seed=5, near_uncertain_start=1.0, new_map_each_episode=True)
    starts = set()
    for _ in range(3):
        td = env.reset()
        beside = beside_uncertain_cells(env.event_map).reshape(64, -1)
        assert beside.gather(1, env._cell.unsqueeze(1)).all()
        assert not td.get("labels").any()
        assert torch.equal(td.get("observation")[:, -1].reshape(64, -1).argmax(1), env._cell)
        starts.update(env._cell.tolist())
    assert len(starts) > 20
    centre = CENTRE * GRID_SIZE + CENTRE
    half = GridLTLEnv(num_envs=512, seed=3, near_uncertain_start=0.5)
    assert not beside_uncertain_cells(half.event_map)[0].reshape(-1)[centre]  # so every draw leaves the centre
    half.reset()
    moved = float((half._cell != centre).float().mean())
    assert 0.43 < moved < 0.57  # Binomial(512, 0.5): 3 standard deviations are 0.066
    for bad in (-0.1, 1.5, True, "0.5"):
        with pytest.raises(ValueError, match="near_uncertain_start must be a probability"):
            GridLTLEnv(num_envs=1, near_uncertain_start=bad)


def test_agent_centric_view_rolls_the_map_onto_the_agent():
    """agent_centric=True: at every step the event channels are the fixed view rolled (on the torus) so that
    the agent's cell is the centre pixel, the agent channel is the centre alone, and labels, rewards' inputs
    and positions are the fixed-view env's; the cell under the agent is the centre pixel's events."""
    centric = GridLTLEnv(num_envs=4, seed=11, agent_centric=True)
    fixed = GridLTLEnv(num_envs=4, seed=11)
    check_env_specs(GridLTLEnv(num_envs=4, seed=11, agent_centric=True))  # its own instance: no draw shifted
    tc, tf = centric.reset(), fixed.reset()
    assert torch.equal(tc["observation"], tf["observation"])  # the agent starts at the centre: no roll
    moves = torch.tensor([[UP, RIGHT, DOWN, LEFT], [RIGHT, RIGHT, UP, STAY], [DOWN, LEFT, LEFT, UP]] * 4)
    seen = set()
    for a in moves:
        tc = step_mdp(centric.step(tc.set("action", a)))
        tf = step_mdp(fixed.step(tf.set("action", a)))
        assert torch.equal(centric.agent_pos, fixed.agent_pos) and torch.equal(tc["labels"], tf["labels"])
        oc, of = tc["observation"], tf["observation"]
        for b, (r, c) in enumerate(centric.agent_pos.tolist()):
            seen.add((r, c))
            expected = torch.roll(of[b, :-1], shifts=(CENTRE - r, CENTRE - c), dims=(1, 2))
            assert torch.equal(oc[b, :-1], expected)
            assert oc[b, -1, CENTRE, CENTRE] == 1 and oc[b, -1].sum() == 1
            assert torch.equal(oc[b, :-1, CENTRE, CENTRE], of[b, :-1, r, c])  # what the agent stands on
    assert len(seen) > 8  # the rolls were checked from many cells, across the wrap-round
    with pytest.raises(TypeError, match="agent_centric must be a bool"):
        GridLTLEnv(num_envs=1, agent_centric=1)


def test_agent_centric_view_function_checks_its_input():
    from laqbl_rl.envs.grid import agent_centric_view

    obs = torch.zeros(2, 12, 7, 7)
    obs[:, 4, 0, 6] = 1.0  # an event at (0, 6)
    out = agent_centric_view(obs, torch.tensor([0 * 7 + 6, 6 * 7 + 0]))
    assert out.shape == (2, 13, 7, 7)
    assert out[0, 4, CENTRE, CENTRE] == 1  # agent on the event
    # agent at (6, 0): the event at (0, 6) is one row down and one column left across the wrap-round
    assert out[1, 4, CENTRE + 1, CENTRE - 1] == 1 and out[1, 4].sum() == 1
    with pytest.raises(ValueError, match="odd square map"):
        agent_centric_view(torch.zeros(1, 12, 6, 6), torch.tensor([0]))
