"""The paper's QFR in :class:`laqbl_rl.metrics.EpisodeMetrics`: query failures / queries made on empty cells.

A hand-built feed of three episodes with known counters, and a scripted rollout of the real grid stack in
which the empty-cell queries and the failures are counted independently from the step data."""

import pytest
import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.methods import QUERY_PHASE
from laqbl_rl.metrics import EpisodeMetrics
from laqbl_rl.transforms.event_detector import EXPERT


def _next(done, failed, queries, empty_queries, steps):
    """A ``next`` tensordict of one step for B = len(done) envs, with the counters the transforms write."""
    b = len(done)
    long = lambda xs: torch.tensor(xs, dtype=torch.long)
    boolean = lambda xs: torch.tensor(xs, dtype=torch.bool)
    return TensorDict({
        keys.REWARD: torch.zeros(b, 1), keys.DONE: boolean(done).unsqueeze(-1),
        keys.TERMINATED: boolean(done).unsqueeze(-1), keys.STEP_COUNT: long(steps).unsqueeze(-1),
        keys.SUCCESS: torch.zeros(b, dtype=torch.bool), keys.COMPLETED_UNCERTAIN: torch.zeros(b, dtype=torch.bool),
        keys.DETECTOR_KIND: torch.full((b,), EXPERT, dtype=torch.long), keys.QUERY_FAILED: boolean(failed),
        keys.QUERY_COUNT: long(queries), keys.EMPTY_QUERY_COUNT: long(empty_queries),
        keys.EMPTY_VISIT_COUNT: torch.zeros(b, dtype=torch.long),
    }, batch_size=[b])


def test_qfr_is_failures_over_empty_cell_queries_of_all_episodes():
    m = EpisodeMetrics(2)
    # env 0: ends by a failure on its 2nd empty-cell query (of 4 queries); env 1 still running
    m.update(_next([True, False], [True, False], [4, 3], [2, 1], [9, 9]))
    # env 0: a new episode, still running; env 1: ends (terminated, no failure) after 3 empty-cell queries
    m.update(_next([False, True], [False, False], [0, 5], [0, 3], [1, 10]))
    # env 0: ends by a failure on its 1st empty-cell query
    m.update(_next([True, False], [True, False], [1, 0], [1, 0], [2, 1]))
    s = m.summary()
    assert m.episodes["empty_queries"] == [2, 3, 1]
    assert m.episodes["empty_query_failures"] == [1, 0, 1]
    assert s["empty_queries"] == 6 and s["empty_query_failures"] == 2
    assert s["qfr"] == pytest.approx(2 / 6)
    assert s["query_failure_rate"] == pytest.approx(2 / 3)  # the per-episode rate stays beside it
    assert s["empty_query_rate"] == pytest.approx(6 / 10)


def test_qfr_is_none_without_empty_cell_queries():
    m = EpisodeMetrics(1)
    m.update(_next([True], [False], [2], [0], [5]))  # two queries, both on event cells
    s = m.summary()
    assert s["empty_queries"] == 0 and s["qfr"] is None


def _scripted_rollout(method, query_every, steps=400, num_envs=2, seed=3):
    """Moves cycle through 0..3 twice each; with query turns the query policy queries on every
    ``query_every``-th query step; ``query_action`` queries every ``query_every``-th step instead of moving."""
    env = make_grid_env(num_envs, method, seed, query_failure_prob=0.5)
    t = {"n": 0}

    def policy(td):
        n = t["n"]
        t["n"] += 1
        move = (n // 2) % 4
        if method == "query_action":
            move = 4 if n % query_every == 0 else move  # action 4 = the query action
        td.set(keys.ACTION, torch.full((num_envs,), move, dtype=torch.long))
        if keys.QUERY in env.action_keys:
            td.set(keys.QUERY, torch.full((num_envs,), int(n % query_every == 0), dtype=torch.long))
        return td

    return env.rollout(steps, policy=policy, break_when_any_done=False)


@pytest.mark.parametrize("method", ["ours", "query_action"])
def test_qfr_of_a_scripted_rollout_matches_the_step_data(method):
    roll = _scripted_rollout(method, query_every=1 if method == "ours" else 3)
    nxt = roll["next"]
    # independent count from the step data: a query asked for at t, on a cell whose labels are empty
    if method == "query_action":
        asked = roll[keys.ACTION] == 4
    else:
        asked = (roll[keys.PHASE] == QUERY_PHASE) & (roll[keys.QUERY] == 1)
    empty = ~nxt[keys.LABELS].any(-1)
    failed = nxt[keys.QUERY_FAILED]
    assert not (failed & ~(asked & empty)).any(), "a failure happened without a query on an empty cell"
    done = nxt[keys.DONE].squeeze(-1)
    want_q, want_f = 0, 0
    for b in range(roll.shape[0]):  # only finished episodes count: the steps up to each env's last done
        last = int(done[b].nonzero().max())
        want_q += int((asked & empty)[b, : last + 1].sum())
        want_f += int(failed[b, : last + 1].sum())
    m = EpisodeMetrics(roll.shape[0])
    m.update_batch(roll)
    s = m.summary()
    assert want_q > 10 and 0 < want_f < want_q  # the script exercises both outcomes
    assert (s["empty_queries"], s["empty_query_failures"]) == (want_q, want_f)
    assert s["qfr"] == pytest.approx(want_f / want_q)


def test_qfr_is_none_when_the_policy_never_queries():
    roll = _scripted_rollout("ltl2action", query_every=10**9, steps=450)  # query only at n = 0, a move step
    m = EpisodeMetrics(roll.shape[0])
    m.update_batch(roll)
    s = m.summary()
    assert s["episodes"] >= 2 and s["queries_mean"] == 0
    assert s["qfr"] is None and s["query_failure_rate"] == 0.0


def test_diagnostics_per_detector_hand_computed():
    """The ab diagnostics of seven hand-built episodes (Expert 1-5, Beginner 6-7): queried ab, through, switched,
    wrong after through (the share of through episodes that ended on a branch the truth did not take), wrong
    branch, and how episodes end."""
    from laqbl_rl.transforms.event_detector import BEGINNER

    m = EpisodeMetrics(1)
    #        ab  terminated reactive success kind
    rows = [(1, True, True, True, EXPERT),     # through, on the truth's branch
            (1, True, True, False, EXPERT),    # through, on the other branch: reward 0
            (1, True, False, True, EXPERT),    # switched to the other disjunct
            (0, True, False, True, EXPERT),    # never read ab (avoid)
            (1, False, False, False, EXPERT),  # timeout after reading ab: neither through nor switched
            (1, True, True, False, BEGINNER),  # through, wrong
            (1, True, False, True, BEGINNER)]  # switched
    for ab, term, reactive, success, kind in rows:
        for k, v in (("ab_queries", ab), ("terminated", term), ("reactive", reactive), ("success", success),
                     ("kind", kind), ("failed", False), ("return", float(success)), ("discounted_return", 0.0),
                     ("length", 10), ("queries", 1), ("empty_queries", 0), ("empty_query_failures", 0),
                     ("empty_visits", 0), ("completed_weight", 0.5)):
            m.episodes[k].append(v)
    s = m.summary()
    assert s["expert/queried_ab"] == 4 / 5
    assert s["expert/through_after_ab"] == 2 / 4 and s["expert/switched_after_ab"] == 1 / 4
    assert s["expert/wrong_after_through"] == 1 / 2
    assert s["expert/wrong_branch"] == 1 / 5
    assert s["beginner/queried_ab"] == 1.0 and s["beginner/through_after_ab"] == 1 / 2
    assert s["beginner/wrong_after_through"] == 1.0 and s["beginner/wrong_branch"] == 1 / 2
    assert s["end/truth_completed"] == 4 / 7 and s["end/wrong_branch"] == 2 / 7 and s["end/timeout"] == 1 / 7
    # the counts behind wrong_after_through (what the trainer's bonus gate pools over batches)
    assert m.through_counts(EXPERT) == (2, 1) and m.through_counts(BEGINNER) == (1, 1)
