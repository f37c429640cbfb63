"""Decision-point GAE (laqbl_rl.training.advantage): advantages computed by hand on short trajectories,
for both discount clocks (``per_step``: gamma per env step; ``per_decision``: gamma per own decision, the
rewards within a decision's interval undiscounted)."""

import pytest
import torch

from laqbl_rl.training.advantage import decision_point_gae

G, L = 0.9, 0.8


def _run(reward, done, own, value, next_value, next_own, discount="per_step"):
    t = lambda x, dt=torch.float32: torch.tensor([x], dtype=dt)
    return decision_point_gae(t(reward), t(done, torch.bool), t(own, torch.bool), t(value),
                              torch.tensor([next_value]), torch.tensor([next_own]), G, L, discount=discount)


def test_two_actors_alternating_episode_with_reward_on_query_step():
    # steps: 0 move, 1 query, 2 move, 3 query; the task completes on step 3 (reward 1.4, terminated)
    reward = [0.0, 0.0, 0.0, 1.4]
    done = [False, False, False, True]
    v_action = [0.5, 0.1, 0.7, 0.2]  # the action critic on s_0..s_3 (only s_0, s_2 are used)
    v_query = [0.3, 0.4, 0.6, 0.9]
    # action actor (own = move steps 0, 2)
    adv, target, valid = _run(reward, done, [True, False, True, False], v_action, 0.0, True)
    a2 = 0.0 + G * 1.4 - 0.7  # R_2 = r_2 + G r_3 (the query step's reward is the move's outcome); terminal
    a0 = (0.0 + G * 0.0) + G**2 * 0.7 - 0.5 + L * G**2 * a2
    assert adv[0, 2].item() == pytest.approx(a2)
    assert adv[0, 0].item() == pytest.approx(a0)
    assert target[0, 0].item() == pytest.approx(a0 + 0.5)
    assert valid[0].tolist() == [True, False, True, False]
    # query actor (own = query steps 1, 3)
    adv, target, valid = _run(reward, done, [False, True, False, True], v_query, 0.0, False)
    q3 = 1.4 - 0.9
    q1 = (0.0 + G * 0.0) + G**2 * 0.9 - 0.4 + L * G**2 * q3
    assert adv[0, 3].item() == pytest.approx(q3)
    assert adv[0, 1].item() == pytest.approx(q1)
    assert valid[0].tolist() == [False, True, False, True]


def test_episode_boundary_stops_credit_and_bootstrap():
    # steps 0 (move) 1 (query, episode ends: reward 1) | 2 (move of a new episode) 3 (query)
    reward = [0.0, 1.0, 0.0, 0.0]
    done = [False, True, False, False]
    v = [0.2, 0.3, 0.4, 0.5]
    adv, _, valid = _run(reward, done, [True, False, True, False], v, 0.25, True)
    assert adv[0, 0].item() == pytest.approx(G * 1.0 - 0.2)  # no bootstrap across the boundary
    # step 2: R = r2 + G r3 = 0, next own decision is s_4 (the batch's next state, own phase): bootstrap
    assert adv[0, 2].item() == pytest.approx(G**2 * 0.25 - 0.4)
    assert valid[0].tolist() == [True, False, True, False]


def test_decision_cut_by_batch_end_is_invalid():
    # the query actor's last decision (step 3) has its next own decision two steps beyond the batch
    reward = [0.0, 0.0, 0.0, 0.0]
    done = [False] * 4
    _, _, valid = _run(reward, done, [False, True, False, True], [0.0] * 4, 0.0, False)
    assert valid[0].tolist() == [False, True, False, False]


def test_all_own_is_plain_gae():
    reward = [0.0, 1.0, 0.0]
    done = [False, False, True]
    v = [0.1, 0.2, 0.3]
    adv, _, valid = _run(reward, done, [True] * 3, v, 5.0, True)
    d2 = 0.0 - 0.3
    d1 = 1.0 + G * 0.3 - 0.2
    d0 = 0.0 + G * 0.2 - 0.1
    assert adv[0, 2].item() == pytest.approx(d2)
    assert adv[0, 1].item() == pytest.approx(d1 + G * L * d2)
    assert adv[0, 0].item() == pytest.approx(d0 + G * L * (d1 + G * L * d2))
    assert valid.all()


# -- per own decision ---------------------------------------------------------------------------------


def test_per_decision_two_actors_alternating():
    # the episode of the first test: steps 0 move, 1 query, 2 move, 3 query (reward 1.4, terminated)
    reward = [0.0, 0.0, 0.0, 1.4]
    done = [False, False, False, True]
    v_action = [0.5, 0.1, 0.7, 0.2]
    v_query = [0.3, 0.4, 0.6, 0.9]
    adv, target, valid = _run(reward, done, [True, False, True, False], v_action, 0.0, True, "per_decision")
    a2 = 0.0 + 1.4 - 0.7  # R_2 = r_2 + r_3 undiscounted within the interval; terminal: no bootstrap
    a0 = (0.0 + 0.0) + G * 0.7 - 0.5 + L * G * a2  # one gamma to the next own decision, not G^2
    assert adv[0, 2].item() == pytest.approx(a2)
    assert adv[0, 0].item() == pytest.approx(a0)
    assert target[0, 0].item() == pytest.approx(a0 + 0.5)
    assert valid[0].tolist() == [True, False, True, False]
    adv, _, valid = _run(reward, done, [False, True, False, True], v_query, 0.0, False, "per_decision")
    q3 = 1.4 - 0.9
    q1 = 0.0 + G * 0.9 - 0.4 + L * G * q3
    assert adv[0, 3].item() == pytest.approx(q3)
    assert adv[0, 1].item() == pytest.approx(q1)
    assert valid[0].tolist() == [False, True, False, True]


def test_per_decision_long_interval_and_bootstrap():
    # own decisions at steps 0 and 3; rewards 0.5 (step 1) and 0.25 (step 2) fall inside decision 0's interval
    reward = [0.0, 0.5, 0.25, 1.0, 0.0]
    done = [False] * 5
    own = [True, False, False, True, False]
    v = [0.1, 9.0, 9.0, 0.4, 9.0]  # values of non-own steps are never used
    adv, _, valid = _run(reward, done, own, v, 0.8, True, "per_decision")
    a3 = (1.0 + 0.0) + G * 0.8 - 0.4  # s_5 (the batch's next state) is own: bootstrapped with one gamma
    a0 = (0.0 + 0.5 + 0.25) + G * 0.4 - 0.1 + L * G * a3
    assert adv[0, 3].item() == pytest.approx(a3)
    assert adv[0, 0].item() == pytest.approx(a0)
    assert valid[0].tolist() == own
    # the same trajectory per env step discounts inside the interval and by G^3 to step 3
    adv_s, _, _ = _run(reward, done, own, v, 0.8, True, "per_step")
    a3_s = 1.0 + G * 0.0 + G**2 * 0.8 - 0.4
    a0_s = 0.0 + G * 0.5 + G**2 * 0.25 + G**3 * 0.4 - 0.1 + L * G**3 * a3_s
    assert adv_s[0, 0].item() == pytest.approx(a0_s)


def test_per_decision_equals_per_step_for_a_single_actor():
    reward = [0.0, 1.0, 0.0, 0.3]
    done = [False, False, True, False]
    v = [0.1, 0.2, 0.3, 0.4]
    a, t, ok = _run(reward, done, [True] * 4, v, 2.0, True, "per_decision")
    b, u, ok2 = _run(reward, done, [True] * 4, v, 2.0, True, "per_step")
    assert torch.allclose(a, b) and torch.allclose(t, u) and torch.equal(ok, ok2)


def test_unknown_discount_mode_is_refused():
    with pytest.raises(ValueError, match="per_decision"):
        _run([0.0], [False], [True], [0.0], 0.0, True, "per_episode")
