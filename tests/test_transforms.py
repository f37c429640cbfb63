"""Tests of the TorchRL transforms (laqbl_rl.transforms): EventDetector, QueryTurns / QueryAsAction,
BeliefProgression and LabelingFunction, on the grid world through ``make_grid_env`` and stacked on a
gymnasium toy-text env."""

import io
from collections import deque

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, GymEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from laqbl_rl import keys
from laqbl_rl.envs import GridLTLEnv
from laqbl_rl.envs.factory import METHODS, make_grid_env
from laqbl_rl.envs.grid import AB_CELL, EMPTY, GRID_SIZE, MOVES
from laqbl_rl.graphs import FormulaVocabulary, decode
from laqbl_rl.ltl import parse, progress
from laqbl_rl.ltl.samplers import FixedTaskSampler
from laqbl_rl.transforms import (
    ACCURACY,
    BEGINNER,
    EXPERT,
    BeliefProgression,
    EventDetector,
    LabelingFunction,
    QueryAsAction,
    QueryTurns,
    belief_transform_of,
)

torch.set_num_threads(1)

PROPS = GridLTLEnv.propositions
P = len(PROPS)
NULL = P  # the null column of O
VOCAB = FormulaVocabulary(PROPS)
RIGHT = 1

# a grid-like task: two disjuncts through the ab cell (the uncertain disjunction) and a third one
TASK = "F (a & F c) | F (b & F d) | F (e & F f)"
TASK_U = "F (a & F c) | F (b & F d)"
PHI = parse(TASK)


# -- helpers -------------------------------------------------------------------------------------------
def grid_env(num_envs=1, method="ours", seed=0, **kw):
    kw.setdefault("task_sampler", FixedTaskSampler([(TASK, TASK_U)]))
    kw.setdefault("p_expert", 1.0)  # always the Expert: O = 0.95 / 0.05 on the ab cell
    kw.setdefault("query_failure_prob", 0.0)
    return make_grid_env(num_envs, method, seed, **kw)


class Driver:
    """Steps a transformed env from the last output (reset -> step -> step_mdp -> ...)."""

    def __init__(self, env):
        self.env = env
        self.td = None
        self.last = None  # the last env.step output (root = time t, "next" = t+1)

    def reset(self):
        self.td = self.env.reset()
        return self.td

    def step(self, action, query=None):
        b = self.env.batch_size[0]
        td = self.td.clone()
        td.set(keys.ACTION, _vec(action, b))
        if keys.QUERY in self.env.action_keys:
            td.set(keys.QUERY, _vec(0 if query is None else query, b))
        self.last = self.env.step(td)
        self.td = step_mdp(self.last)
        return self.last["next"]


def _vec(x, b):
    return torch.full((b,), x, dtype=torch.int64) if isinstance(x, int) else torch.as_tensor(x, dtype=torch.int64)


def path_to(event_map, src, is_target):
    """Moves (0..3) from src to the nearest cell with is_target(code), on the 7x7 torus; intermediate
    cells are empty (every event is reachable that way on a valid map)."""
    src = tuple(src)
    prev = {src: None}
    queue = deque([src])
    while queue:
        cell = queue.popleft()
        code = int(event_map[cell])
        if cell != src and is_target(code):
            moves = []
            while prev[cell] is not None:
                cell, a = prev[cell]
                moves.append(a)
            return moves[::-1]
        if cell != src and code != EMPTY:
            continue
        for a, (dr, dc) in enumerate(MOVES[:4]):
            nxt = ((cell[0] + dr) % GRID_SIZE, (cell[1] + dc) % GRID_SIZE)
            if nxt not in prev:
                prev[nxt] = (cell, a)
                queue.append(nxt)
    raise AssertionError("no target cell reachable")


def prop_cell(name):
    code = PROPS.index(name)
    return lambda c: c == code


def is_ab(c):
    return c == AB_CELL


def walk(drv, moves, query_last=False):
    """Turns of QueryTurns: each move is a move step then a query step (query 0, except on the last
    move's query step if query_last). Returns the last 'next' td."""
    nxt = None
    for i, a in enumerate(moves):
        assert (drv.td[keys.PHASE] == 0).all()
        drv.step(a, query=1)  # a move step: the query decision is ignored
        q = int(query_last and i == len(moves) - 1)
        nxt = drv.step(RIGHT, query=q)  # a query step: the move is ignored
    return nxt


def decoded(td, i=0):
    """The formulas and weights of env i's belief slots."""
    mask = td[keys.BELIEF_MASK][i]
    out = []
    for s in mask.nonzero().squeeze(-1).tolist():
        f = decode(td[keys.BELIEF_TOKENS][i, s], td[keys.BELIEF_PARENTS][i, s], td[keys.BELIEF_EDGE_TYPES][i, s],
                   VOCAB)
        out.append((f, float(td[keys.BELIEF_WEIGHTS][i, s])))
    return out


def belief_of(td):
    return {k: td[k].clone() for k in (keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES,
                                       keys.BELIEF_WEIGHTS, keys.BELIEF_MASK, keys.PRUNED_MASS)}


def assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


# -- specs ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("num_envs", [1, 64])
@pytest.mark.parametrize("method", METHODS)
def test_check_env_specs(method, num_envs):
    env = make_grid_env(num_envs, method, seed=1)
    check_env_specs(env)
    assert env.batch_size == torch.Size([num_envs])
    k = 1 if method == "ltl2action" else 8
    assert env.observation_spec[keys.BELIEF_MASK].shape == (num_envs, k)
    assert env.observation_spec[keys.BELIEF_TOKENS].shape == (num_envs, k, 64)
    has_query = method in ("ours", "ltl2action")
    assert (keys.QUERY in env.action_keys) == has_query
    assert env.full_action_spec[keys.ACTION].space.n == (5 if method == "query_action" else 4)


# -- EventDetector ----------------------------------------------------------------------------------------
def _labels(name, n):
    labels = torch.zeros(n, P, dtype=torch.bool)
    if name is not None:
        labels[:, PROPS.index(name)] = True
    return labels


@pytest.mark.parametrize("truth", ["a", "b"])
def test_expert_on_ab_cell(truth):
    det = EventDetector(PROPS, seed=3)
    n = 4000
    out = det.detect(_labels(truth, n), torch.full((n,), 0.95))
    assert out.shape == (n, P + 1)
    ab = out[:, :2]
    hi = torch.tensor([0.95, 0.05])
    is_ab = torch.isclose(ab, hi).all(-1)
    is_ba = torch.isclose(ab, hi.flip(0)).all(-1)
    assert (is_ab | is_ba).all()
    assert (out[:, 2:] == 0).all()  # nothing on c..l and null
    assert torch.allclose(out.sum(-1), torch.ones(n))
    correct = is_ab if truth == "a" else is_ba
    freq = correct.float().mean().item()
    assert abs(freq - 0.95) < 0.025  # sd ~ 0.0034: a generous bound
    assert freq < 1.0  # the Expert does make mistakes


def test_draws_are_independent_per_query():
    det = EventDetector(PROPS, seed=0)
    outs = [det.detect(_labels("a", 1), torch.tensor([0.95]))[0, 0].item() for _ in range(400)]
    assert {round(o, 4) for o in outs} == {0.95, 0.05}


def test_beginner_on_ab_cell():
    det = EventDetector(PROPS, seed=0)
    out = det.detect(_labels("b", 100), torch.full((100,), 0.5))
    assert torch.allclose(out[:, :2], torch.full((100, 2), 0.5))
    assert (out[:, 2:] == 0).all()


@pytest.mark.parametrize("name", ["c", "h", "l"])
def test_certain_cell_is_one_hot(name):
    det = EventDetector(PROPS, seed=0)
    out = det.detect(_labels(name, 50), torch.full((50,), 0.5))
    expected = torch.zeros(50, P + 1)
    expected[:, PROPS.index(name)] = 1.0
    assert torch.equal(out, expected)


def test_empty_cell_is_null():
    det = EventDetector(PROPS, seed=0)
    out = det.detect(_labels(None, 20), torch.full((20,), 0.95))
    expected = torch.zeros(20, P + 1)
    expected[:, NULL] = 1.0
    assert torch.equal(out, expected)


def test_mixed_rows():
    det = EventDetector(PROPS, seed=0)
    labels = torch.cat([_labels(None, 1), _labels("c", 1), _labels("a", 1)])
    out = det.detect(labels, torch.tensor([0.5, 0.5, 1.0]))
    assert out[0, NULL] == 1 and out[0].sum() == 1
    assert out[1, 2] == 1 and out[1].sum() == 1
    assert out[2, 0] == 1 and out[2].sum() == 1  # p = 1: always right


def test_two_true_labels_raise():
    det = EventDetector(PROPS, seed=0)
    labels = _labels("a", 2)
    labels[1, 3] = True
    with pytest.raises(ValueError):
        det.detect(labels, torch.full((2,), 0.95))


@pytest.mark.parametrize("kw", [{"p_expert": -0.1}, {"p_expert": 1.5}, {"p_high": 1.01}, {"p_low": -1.0}])
def test_probabilities_checked(kw):
    with pytest.raises(ValueError):
        EventDetector(PROPS, **kw)


def test_bad_kind_and_groups_raise():
    with pytest.raises(ValueError):
        EventDetector(PROPS, kind="oracle")
    with pytest.raises(ValueError):
        EventDetector(PROPS, uncertain_groups=(("a", "zz"),))
    with pytest.raises(ValueError):
        EventDetector(PROPS, uncertain_groups=(("a",),))


def test_accuracy_kind_confidences():
    env = make_grid_env(512, "ours", seed=2, detector="accuracy")
    td = env.reset()
    det = env.transform[0]
    conf = det.confidence
    assert conf.shape == (512,)
    pct = conf * 100
    assert torch.allclose(pct, pct.round(), atol=1e-4)
    assert (pct.round() >= 60).all() and (pct.round() <= 100).all()
    assert len(set(pct.round().long().tolist())) >= 35  # 41 possible values, 512 draws
    assert (td[keys.DETECTOR_KIND] == ACCURACY).all()
    # the detector reports the episode's confidence on the ab cell
    out = det.detect(_labels("a", 512), conf)
    assert torch.allclose(out[:, :2].max(-1).values, torch.maximum(conf, 1 - conf))


@pytest.mark.parametrize("p_expert", [0.0, 0.3, 1.0])
def test_per_episode_kind_frequency(p_expert):
    env = make_grid_env(1000, "ours", seed=5, p_expert=p_expert)
    td = env.reset()
    kind = td[keys.DETECTOR_KIND]
    assert set(kind.unique().tolist()) <= {EXPERT, BEGINNER}
    freq = (kind == EXPERT).float().mean().item()
    assert abs(freq - p_expert) < 0.06  # sd <= 0.016
    conf = env.transform[0].confidence
    assert torch.allclose(conf, torch.where(kind == EXPERT, 0.95, 0.5))
    # drawn once per episode: steps do not redraw
    drv = Driver(env)
    drv.td = td
    for _ in range(4):
        nxt = drv.step(0, query=1)
        assert torch.equal(nxt[keys.DETECTOR_KIND], kind)
    # a new episode redraws
    td2 = env.reset()
    assert not torch.equal(td2[keys.DETECTOR_KIND], kind) or p_expert in (0.0, 1.0)


# -- QueryTurns -----------------------------------------------------------------------------------------
def test_phases_alternate_and_query_steps_stay():
    env = grid_env(3)
    drv = Driver(env)
    td = drv.reset()
    assert (td[keys.PHASE] == 0).all()
    base = env.base_env
    for t in range(8):
        phase = int(drv.td[keys.PHASE][0])
        assert (drv.td[keys.PHASE] == t % 2).all()
        before = base.agent_pos
        nxt = drv.step([RIGHT, 0, 2], query=0)
        after = base.agent_pos
        if phase == 1:
            assert torch.equal(before, after)  # the base env received the noop
        else:
            assert not torch.equal(before[0], after[0])  # right moves on a 7x7 torus
        assert torch.equal(drv.last[keys.ACTION], torch.tensor([RIGHT, 0, 2]))  # what the policy wrote
        assert (nxt[keys.PHASE] == 1 - phase).all()


def test_evidence_is_detector_output_on_queried_query_steps():
    env = grid_env(8, seed=3, p_expert=0.5)
    drv = Driver(env)
    drv.reset()
    g = torch.Generator().manual_seed(0)
    null = torch.zeros(8, P + 1)
    null[:, NULL] = 1.0
    n_queried = 0
    for _ in range(80):
        action = torch.randint(0, 4, (8,), generator=g)
        query = torch.randint(0, 2, (8,), generator=g)
        phase = drv.td[keys.PHASE].clone()
        nxt = drv.step(action, query)
        queried = (phase == 1) & (query == 1)
        assert torch.equal(nxt[keys.QUERIED], queried)
        expected = torch.where(queried.unsqueeze(-1), nxt[keys.DETECTOR_OUTPUT], null)
        assert torch.equal(nxt[keys.EVIDENCE], expected)
        n_queried += int(queried.sum())
        if nxt[keys.DONE].any():
            drv.td = env.reset(drv.td.set("_reset", nxt[keys.DONE].clone()))
    assert n_queried > 20


def test_counters_on_a_scripted_trajectory():
    env = grid_env(1, seed=4)
    drv = Driver(env)
    drv.reset()
    base = env.base_env
    emap = base.event_map[0]
    centre = tuple(base.agent_pos[0].tolist())
    # an empty neighbour of the start cell (one exists: every cell is reachable through empty cells)
    nbr = next(a for a, (dr, dc) in enumerate(MOVES[:4])
               if emap[(centre[0] + dr) % GRID_SIZE, (centre[1] + dc) % GRID_SIZE] == EMPTY)
    back = {0: 2, 1: 3, 2: 0, 3: 1}[nbr]

    def counts(td):
        return (int(td[keys.QUERY_COUNT]), int(td[keys.EMPTY_QUERY_COUNT]), int(td[keys.EMPTY_VISIT_COUNT]))

    assert counts(drv.td) == (0, 0, 0)
    assert counts(drv.step(nbr, query=1)) == (0, 0, 1)  # move onto an empty cell; query ignored
    assert counts(drv.step(RIGHT, query=1)) == (1, 1, 1)  # query on the empty cell
    assert counts(drv.step(back, query=1)) == (1, 1, 2)  # back to the (empty) start cell
    assert counts(drv.step(RIGHT, query=0)) == (1, 1, 2)  # query step without query
    moves = path_to(emap, base.agent_pos[0].tolist(), prop_cell("e"))  # e is in the task's third disjunct
    walk(drv, moves[:-1])  # empty cells, no queries
    assert counts(drv.td) == (1, 1, 2 + len(moves) - 1)
    drv.step(moves[-1])  # onto the e cell: not an empty visit
    nxt = drv.step(RIGHT, query=1)  # query on e: not an empty query
    assert nxt[keys.LABELS][0, PROPS.index("e")]
    assert counts(nxt) == (2, 1, 2 + len(moves) - 1)
    assert not nxt[keys.DONE].any()
    # a new episode starts from zero
    assert counts(env.reset()) == (0, 0, 0)


def _to_empty_neighbour(drv):
    base = drv.env.base_env
    emap = base.event_map[0]
    r, c = base.agent_pos[0].tolist()
    return next(a for a, (dr, dc) in enumerate(MOVES[:4])
                if emap[(r + dr) % GRID_SIZE, (c + dc) % GRID_SIZE] == EMPTY)


def test_query_failure_on_empty_cell():
    env = grid_env(8, seed=6, query_failure_prob=1.0)
    drv = Driver(env)
    drv.reset()
    a = _to_empty_neighbour(drv)
    nxt = drv.step(a)
    assert not nxt[keys.LABELS].any()
    nxt = drv.step(RIGHT, query=0)  # no query: no failure
    assert not nxt[keys.DONE].any() and not nxt[keys.QUERY_FAILED].any()
    drv.step(RIGHT, query=1)
    nxt = drv.step(RIGHT, query=1)  # query on the empty cell
    assert nxt[keys.QUERY_FAILED].all()
    assert nxt[keys.TERMINATED].all() and nxt[keys.DONE].all()
    assert (nxt[keys.REWARD] == 0).all()
    assert not nxt[keys.QUERIED].any()  # nothing reached the belief
    assert (nxt[keys.EVIDENCE][:, NULL] == 1).all()
    assert not nxt[keys.SUCCESS].any()
    assert (nxt[keys.QUERY_COUNT] == 1).all() and (nxt[keys.EMPTY_QUERY_COUNT] == 1).all()


def test_query_on_event_cell_never_fails():
    env = grid_env(4, seed=6, query_failure_prob=1.0)
    drv = Driver(env)
    drv.reset()
    base = env.base_env
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), prop_cell("g"))
    nxt = walk(drv, moves, query_last=True)
    assert nxt[keys.LABELS][:, PROPS.index("g")].all()
    assert nxt[keys.QUERIED].all() and not nxt[keys.QUERY_FAILED].any() and not nxt[keys.DONE].any()


def test_no_query_failure_with_prob_zero():
    env = grid_env(8, seed=6, query_failure_prob=0.0)
    drv = Driver(env)
    drv.reset()
    a = _to_empty_neighbour(drv)
    back = {0: 2, 1: 3, 2: 0, 3: 1}[a]
    for t in range(40):  # shuttle between two empty cells, querying at every query step
        drv.step(a if t % 2 == 0 else back)
        nxt = drv.step(RIGHT, query=1)
        assert not nxt[keys.LABELS].any()
        assert nxt[keys.QUERIED].all()
        assert not nxt[keys.QUERY_FAILED].any() and not nxt[keys.DONE].any()
    assert (nxt[keys.EMPTY_QUERY_COUNT] == 40).all()


def test_regular_query():
    env = grid_env(4, "regular_query", seed=1)
    assert env.action_keys == [keys.ACTION]
    assert isinstance(env.transform[1], QueryTurns) and not env.transform[1].query_policy
    drv = Driver(env)
    drv.reset()
    for t in range(10):  # noqa: B007  (t is checked after the loop)
        phase = int(drv.td[keys.PHASE][0])
        before = env.base_env.agent_pos
        nxt = drv.step(RIGHT)
        assert (nxt[keys.QUERIED] == bool(phase)).all()
        if phase == 1:
            assert torch.equal(before, env.base_env.agent_pos)
            assert torch.equal(nxt[keys.EVIDENCE], nxt[keys.DETECTOR_OUTPUT])
        else:
            assert (nxt[keys.EVIDENCE][:, NULL] == 1).all()
        if nxt[keys.DONE].any():
            break
    assert t >= 3


def test_query_as_action():
    env = grid_env(2, "query_action", seed=1)
    assert env.action_keys == [keys.ACTION]
    assert env.full_action_spec[keys.ACTION].space.n == 5
    assert isinstance(env.transform[1], QueryAsAction)
    drv = Driver(env)
    drv.reset()
    base = env.base_env
    before = base.agent_pos
    nxt = drv.step([4, RIGHT])
    after = base.agent_pos
    assert torch.equal(after[0], before[0])  # query: stays
    assert not torch.equal(after[1], before[1])  # move
    assert nxt[keys.QUERIED].tolist() == [True, False]
    assert nxt[keys.QUERY_COUNT].tolist() == [1, 0]
    assert torch.equal(nxt[keys.EVIDENCE][0], nxt[keys.DETECTOR_OUTPUT][0])
    assert nxt[keys.EVIDENCE][1, NULL] == 1
    assert torch.equal(drv.last[keys.ACTION], torch.tensor([4, RIGHT]))
    nxt = drv.step([4, 4])
    assert nxt[keys.QUERIED].all()
    assert torch.equal(base.agent_pos, after)


# -- BeliefProgression on the grid ------------------------------------------------------------------------
def _query_at_ab(method="ours", seed=0, **kw):
    """Drive a B=1 env to the nearest ab cell and query there. Returns (env, driver, next td)."""
    env = grid_env(1, method, seed=seed, **kw)
    drv = Driver(env)
    td = drv.reset()
    assert decoded(td) == [(PHI, 1.0)]
    base = env.base_env
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), is_ab)
    walk(drv, moves[:-1])
    nxt = drv.step(moves[-1])  # the move step onto the ab cell: labels show the event, no query yet
    assert int(base.event_map[0][tuple(base.agent_pos[0].tolist())]) == AB_CELL
    assert nxt[keys.LABELS].any() and not nxt[keys.QUERIED].any()
    assert decoded(nxt) == [(PHI, 1.0)]
    assert env.transform[2].episodes[0].truth is PHI  # the truth progresses only when queried
    nxt = drv.step(RIGHT, query=1)
    assert nxt[keys.QUERIED].all()
    return env, drv, nxt


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_belief_after_query_on_ab_cell(seed):
    env, _drv, nxt = _query_at_ab(seed=seed)
    truth = PROPS[int(env.base_env.group_truth[0, 0])]
    assert nxt[keys.LABELS][0, PROPS.index(truth)]
    o = nxt[keys.DETECTOR_OUTPUT][0]
    assert sorted([round(float(o[0]), 4), round(float(o[1]), 4)]) == [0.05, 0.95]
    assert nxt[keys.BELIEF_MASK][0].sum() == 2
    slots = decoded(nxt)
    assert [w for _, w in slots] == pytest.approx(sorted([float(o[0]), float(o[1])], reverse=True))
    expected = {progress(PHI, frozenset({"a"})): float(o[0]), progress(PHI, frozenset({"b"})): float(o[1])}
    assert {f: w for f, w in slots} == pytest.approx(expected)
    assert float(nxt[keys.BELIEF_WEIGHTS][0].sum()) == pytest.approx(1.0)
    assert env.transform[2].episodes[0].truth is progress(PHI, frozenset({truth}))
    assert not nxt[keys.DONE].any() and nxt[keys.REWARD].item() == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_truth_slot_marks_the_slot_that_holds_the_hidden_truth(seed):
    """truth_slot (privileged, for a critic): phi's slot before any query; after the ab reading the slot of
    prog(truth, phi), which is the heavy slot or the light one as the detector was right or wrong."""
    env, _drv, nxt = _query_at_ab(seed=seed)
    truth = env.transform[2].episodes[0].truth
    slots = [f for f, _ in decoded(nxt)]
    marked = nxt[keys.TRUTH_SLOT][0]
    assert marked.dtype == torch.bool and int(marked.sum()) == 1
    assert slots[int(marked.nonzero())] is truth
    assert not (marked & ~nxt[keys.BELIEF_MASK][0]).any()
    assert env.observation_spec[keys.TRUTH_SLOT].shape == nxt[keys.BELIEF_MASK].shape
    fresh = env.reset()
    assert fresh[keys.TRUTH_SLOT][0].tolist()[:1] == [True] and int(fresh[keys.TRUTH_SLOT][0].sum()) == 1


def test_truth_slot_is_empty_when_the_single_most_likely_branch_is_not_the_truth():
    """LTL2Action's one branch: truth_slot marks it while it is the truth, nothing once a wrong most-likely
    reading has taken it off the truth."""
    seen = set()
    for seed in range(12):
        env, _drv, nxt = _query_at_ab(seed=seed, method="ltl2action", p_expert=0.0)  # Beginner: 0.5 / 0.5, a coin
        truth = env.transform[2].episodes[0].truth
        (formula, _w), = decoded(nxt)
        assert bool(nxt[keys.TRUTH_SLOT][0, 0]) is (formula is truth)
        seen.add(formula is truth)
    assert seen == {True, False}


@pytest.mark.parametrize(
    "target, reward, success, completed_u, truth_u",
    [
        ("truth", 1.4, True, True, True),  # completes the truth's branch of the uncertain disjunct
        ("wrong", 0.0, False, True, False),  # completes the other branch: the truth is not satisfied
        ("other", 1.0, True, False, False),  # completes the third disjunct (e then f)
    ],
)
def test_completing_a_branch(target, reward, success, completed_u, truth_u):
    env, drv, nxt = _query_at_ab(seed=1)
    base = env.base_env
    truth = PROPS[int(base.group_truth[0, 0])]
    follow = {"a": "c", "b": "d"}
    if target == "other":
        plan = ["e", "f"]
    else:
        wrong = "b" if truth == "a" else "a"
        plan = [follow[truth] if target == "truth" else follow[wrong]]
    for i, name in enumerate(plan):
        assert not nxt[keys.DONE].any()
        moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), prop_cell(name))
        nxt = walk(drv, moves, query_last=True)
        assert nxt[keys.LABELS][0, PROPS.index(name)]
        if i < len(plan) - 1:
            assert nxt[keys.BELIEF_MASK][0].sum() == 2  # both branches progressed by e
            assert nxt[keys.REWARD].item() == 0.0
    assert nxt[keys.TERMINATED].all() and nxt[keys.DONE].all()
    assert nxt[keys.REWARD].item() == pytest.approx(reward)
    assert nxt[keys.SUCCESS].item() is success
    assert nxt[keys.COMPLETED_UNCERTAIN].item() is completed_u
    assert nxt[keys.TRUTH_UNCERTAIN].item() is truth_u
    assert not nxt[keys.QUERY_FAILED].any()


@pytest.mark.parametrize("veto", [0.0, 0.5])
def test_light_query_veto_voids_the_reading_that_completes_the_light_branch_alone(veto):
    env, drv, nxt = _query_at_ab(seed=1, light_query_veto=veto)
    base, progression = env.base_env, env.transform[2]
    o = nxt[keys.DETECTOR_OUTPUT][0]
    light, heavy = ("a", "b") if float(o[0]) < float(o[1]) else ("b", "a")
    follow = {"a": "c", "b": "d"}
    before, truth_before = decoded(nxt), progression.episodes[0].truth
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), prop_cell(follow[light]))
    nxt = walk(drv, moves, query_last=True)  # query on the 0.05 branch's goal
    assert nxt[keys.QUERIED].all()  # the query was made (and counts)
    if veto == 0.0:  # the paper's rule: a branch with positive belief completed, the episode ends
        assert nxt[keys.DONE].all() and nxt[keys.COMPLETED_WEIGHT].item() == pytest.approx(0.05)
        assert progression.vetoes == 0
        return
    assert not nxt[keys.DONE].any() and nxt[keys.REWARD].item() == 0.0
    assert decoded(nxt) == before and progression.episodes[0].truth is truth_before  # nothing progressed
    assert progression.vetoes == 1
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), prop_cell(follow[heavy]))
    nxt = walk(drv, moves, query_last=True)  # the heavy branch's goal is not vetoed: the episode ends on it
    assert nxt[keys.DONE].all() and nxt[keys.COMPLETED_WEIGHT].item() == pytest.approx(0.95)
    assert progression.vetoes == 1


def test_light_query_veto_is_checked():
    with pytest.raises(ValueError, match="light_query_veto must be in"):
        grid_env(1, light_query_veto=1.5)


def test_bonus_schedule_sets_each_episodes_bonus_at_its_reset_and_pays_it():
    """env.bonus_start / bonus_anneal_frames: an episode reset after f frames pays annealed_bonus(f) (the transform
    counts B frames per step from frames_done); a completion of the uncertain disjunct pays 1 + that bonus."""
    from laqbl_rl.belief import annealed_bonus

    b, anneal = 8, 400
    env = grid_env(b, seed=2, p_expert=0.5, bonus_start=1.2, bonus_anneal_frames=anneal)
    belief_t = env.transform[2]
    td = env.reset()
    assert [ep.bonus for ep in belief_t.episodes] == pytest.approx([1.2] * b)
    frames, reset_at, paid = 0, [0] * b, 0
    for _ in range(600):
        td = env.rand_action(td)
        td, nxt_root = env.step_and_maybe_reset(td)
        frames += b
        assert belief_t.frames == frames
        nxt = td["next"]
        for i in nxt[keys.DONE].reshape(-1).nonzero().squeeze(-1).tolist():
            if nxt[keys.TRUTH_UNCERTAIN][i]:
                assert nxt[keys.REWARD][i].item() == pytest.approx(1.0 + annealed_bonus(reset_at[i], 0.4, 1.2, anneal))
                paid += 1
            reset_at[i] = frames
            assert belief_t.episodes[i].bonus == pytest.approx(annealed_bonus(frames, 0.4, 1.2, anneal))
        td = nxt_root
    assert paid > 0 and belief_t.current_bonus == 0.4
    # a resumed run's env starts where the schedule was: past it, the bonus is the final one
    late = grid_env(2, seed=2, bonus_start=1.2, bonus_anneal_frames=anneal, frames_done=anneal // 2)
    late.reset()
    assert [ep.bonus for ep in late.transform[2].episodes] == pytest.approx([0.8, 0.8])
    with pytest.raises(ValueError, match="bonus_anneal_frames >= 1"):
        grid_env(1, bonus_start=1.0)


def test_no_reward_before_termination():
    env = grid_env(16, seed=3, p_expert=0.5)
    roll = env.rollout(150, break_when_any_done=False)
    nxt = roll["next"]
    assert (nxt[keys.REWARD][~nxt[keys.TERMINATED]] == 0).all()
    assert torch.allclose(nxt[keys.BELIEF_WEIGHTS].sum(-1), torch.ones(nxt.batch_size))
    assert (nxt[keys.BELIEF_WEIGHTS][~nxt[keys.BELIEF_MASK]] == 0).all()
    assert (nxt[keys.SUCCESS] <= nxt[keys.TERMINATED].squeeze(-1)).all()


def test_ltl2action_uses_one_slot():
    env, _drv, nxt = _query_at_ab("ltl2action", seed=2)
    assert nxt[keys.BELIEF_MASK].shape == (1, 1)
    o = nxt[keys.DETECTOR_OUTPUT][0]
    top = "a" if o[0] > o[1] else "b"
    assert decoded(nxt) == [(progress(PHI, frozenset({top})), 1.0)]
    # a random rollout with queries never uses more than the one slot
    env = grid_env(16, "ltl2action", seed=3, p_expert=0.5)
    roll = env.rollout(150, break_when_any_done=False)
    assert roll[keys.BELIEF_MASK].shape[-1] == 1
    assert roll[keys.BELIEF_MASK].all() and roll["next", keys.BELIEF_MASK].all()
    assert (roll["next", keys.BELIEF_WEIGHTS] == 1).all()
    assert roll["next", keys.QUERIED].any()


def test_pruned_mass_stays_in_its_spec():
    """K = 1 with the Beginner (0.5 / 0.5): every query on the ab cell that splits the belief drops half
    of it. ``pruned_mass`` is declared Bounded(0, 1) ("belief mass dropped by the K cap this episode")."""
    env = grid_env(1, seed=0, max_support=1, p_expert=0.0)
    spec = env.observation_spec[keys.PRUNED_MASS]
    drv = Driver(env)
    drv.reset()
    base = env.base_env
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), is_ab)
    nxt = walk(drv, moves, query_last=True)
    assert nxt[keys.PRUNED_MASS].item() == pytest.approx(0.5)
    assert nxt[keys.BELIEF_MASK].sum() == 1
    off = _to_empty_neighbour(drv)
    back = {0: 2, 1: 3, 2: 0, 3: 1}[off]
    for _ in range(3):  # step off the ab cell and back, query again
        walk(drv, [off])
        nxt = walk(drv, [back], query_last=True)
        assert nxt[keys.QUERIED].all() and not nxt[keys.DONE].any()
        assert spec.is_in(nxt[keys.PRUNED_MASS]), float(nxt[keys.PRUNED_MASS])
        assert 0.0 < nxt[keys.PRUNED_MASS].item() <= 1.0


# -- partial resets ----------------------------------------------------------------------------------------
def test_partial_reset_leaves_other_envs_alone():
    env = grid_env(4, seed=1)
    drv = Driver(env)
    drv.reset()
    base = env.base_env
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), is_ab)  # one map for all 4 envs
    nxt = walk(drv, moves, query_last=True)
    assert (nxt[keys.BELIEF_MASK].sum(-1) == 2).all()
    truth0 = PROPS[int(base.group_truth[0, 0])]
    moves = path_to(base.event_map[0], base.agent_pos[0].tolist(), prop_cell({"a": "c", "b": "d"}[truth0]))
    for i, a in enumerate(moves):  # all envs move together; only env 0 queries, at the end
        drv.step(a)
        nxt = drv.step(RIGHT, query=[int(i == len(moves) - 1), 0, 0, 0])
    assert nxt[keys.DONE].squeeze(-1).tolist() == [True, False, False, False]
    assert nxt[keys.REWARD][0].item() == pytest.approx(1.4)
    drv.step(0)  # one more move step: the phase of the envs is now 1
    assert (drv.td[keys.PHASE] == 1).all()
    before = belief_of(drv.td)
    phase_before = drv.td[keys.PHASE].clone()
    episodes_before = list(env.transform[2].episodes)
    mask = torch.tensor([[True], [False], [False], [False]])
    td = env.reset(drv.td.clone().set("_reset", mask))
    after = belief_of(td)
    others = slice(1, 4)
    for k in before:
        assert torch.equal(after[k][others], before[k][others]), k
    assert torch.equal(td[keys.PHASE][others], phase_before[others])
    assert env.transform[2].episodes[1:] == episodes_before[1:]
    assert env.transform[2].episodes[0] is not episodes_before[0]
    # the reset env: a fresh belief
    assert td[keys.PHASE][0] == 0
    assert td[keys.BELIEF_MASK][0].sum() == 1 and td[keys.BELIEF_WEIGHTS][0, 0] == 1.0
    assert decoded(td, 0) == [(PHI, 1.0)]
    assert td[keys.PRUNED_MASS][0] == 0
    assert td[keys.QUERY_COUNT][0] == 0 and (td[keys.QUERY_COUNT][others] == 1).all()
    assert not td[keys.DONE].any()
    # and the episode goes on for the others
    drv.td = td
    nxt = drv.step(RIGHT, query=0)
    assert torch.equal(nxt[keys.BELIEF_WEIGHTS][others], before[keys.BELIEF_WEIGHTS][others])


# -- state_dict ---------------------------------------------------------------------------------------------
def _random_steps(drv, n, g):
    outs = []
    for _ in range(n):
        b = drv.env.batch_size[0]
        nxt = drv.step(torch.randint(0, 4, (b,), generator=g), torch.randint(0, 2, (b,), generator=g))
        outs.append(nxt)
        if nxt[keys.DONE].any():
            drv.td = drv.env.reset(drv.td.set("_reset", nxt[keys.DONE].clone()))
    return outs


def _played_pair():
    """Two envs built the same way with the same base-env history: env1 played with queries, env2 made
    the same moves without querying (a different belief), then its transforms' random state is disturbed."""

    def build():  # long tasks, no query failure: nothing ends during the first 30 steps
        return make_grid_env(4, "ours", seed=11, p_expert=0.5, depth=4, query_failure_prob=0.0, max_steps=100)

    env1, env2 = build(), build()
    d1, d2 = Driver(env1), Driver(env2)
    d1.reset()
    d2.reset()
    moves_g = torch.Generator().manual_seed(0)
    for _ in range(30):
        a = torch.randint(0, 4, (4,), generator=moves_g)
        q = torch.randint(0, 2, (4,), generator=moves_g)
        n1 = d1.step(a, q)
        n2 = d2.step(a, 0)
        assert not n1[keys.DONE].any() and not n2[keys.DONE].any()
    assert torch.equal(env1.base_env.agent_pos, env2.base_env.agent_pos)
    assert not torch.equal(d1.td[keys.BELIEF_WEIGHTS], d2.td[keys.BELIEF_WEIGHTS])
    det2, q2, bp2 = env2.transform[0], env2.transform[1], env2.transform[2]
    det2.generator.manual_seed(999)
    det2.confidence = torch.full((4,), 0.77)
    q2.generator.manual_seed(999)
    bp2.rng.seed(999)
    return (env1, d1), (env2, d2)


def _check_continues_identically(d1, d2):
    d2.td = d1.td.clone()  # the tensordict carried by the caller: take env1's
    g1, g2 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    outs1, outs2 = _random_steps(d1, 120, g1), _random_steps(d2, 120, g2)
    for t, (o1, o2) in enumerate(zip(outs1, outs2)):
        for k in (keys.DETECTOR_OUTPUT, keys.DETECTOR_KIND, keys.EVIDENCE, keys.REWARD, keys.DONE):
            assert torch.equal(o1[k], o2[k]), (t, k)
        b1, b2 = belief_of(o1), belief_of(o2)
        for k in b1:
            assert torch.equal(b1[k], b2[k]), (t, k)
    assert any(o[keys.QUERIED].any() for o in outs1)
    assert any(o[keys.DONE].any() for o in outs1)  # resets (new tasks, new detector draws) are covered


def test_state_dict_round_trip():
    """Through a checkpoint file: torch.save(env1.transform.state_dict()) -> env2.transform.load_state_dict."""
    (env1, d1), (env2, d2) = _played_pair()
    buf = io.BytesIO()
    torch.save(env1.transform.state_dict(), buf)
    buf.seek(0)
    env2.transform.load_state_dict(torch.load(buf, weights_only=False))
    assert torch.equal(env2.transform[0].confidence, env1.transform[0].confidence)
    assert [e.to_state() for e in env2.transform[2].episodes] == [e.to_state() for e in env1.transform[2].episodes]
    _check_continues_identically(d1, d2)


def test_state_dict_round_trip_in_memory():
    """env2.transform.load_state_dict(env1.transform.state_dict()) between two live envs."""
    (env1, d1), (env2, d2) = _played_pair()
    env2.transform.load_state_dict(env1.transform.state_dict())
    _check_continues_identically(d1, d2)


def test_state_dict_saved_before_truth_slot_existed_rebuilds_it():
    """A BeliefProgression state without the truth_slot buffer (written before the key existed) loads: the
    marks are rebuilt from the episodes, equal to the source's, and the env continues identically."""
    (env1, d1), (env2, d2) = _played_pair()
    state = env1.transform.state_dict()
    extra = next(k for k in state if k.endswith("_extra_state") and "buffers" in state[k])
    saved = state[extra]["buffers"].pop(keys.TRUTH_SLOT)
    assert saved.any()  # there was something to rebuild
    env2.transform.load_state_dict(state)
    torch.testing.assert_close(env2.transform[2]._belief_buffers[keys.TRUTH_SLOT], saved)
    _check_continues_identically(d1, d2)


def test_load_state_dict_does_not_alias_the_source():
    """As with nn.Module buffers, loading copies: the source env running on must not change the target."""
    env1, env2 = make_grid_env(4, "ours", seed=11), make_grid_env(4, "ours", seed=11)
    env1.reset()
    env2.reset()
    env2.transform.load_state_dict(env1.transform.state_dict())
    det1, det2 = env1.transform[0], env2.transform[0]
    conf, kind = det2.confidence.clone(), det2.detector_kind.clone()
    weights = env2.transform[2].state_dict()["_extra_state"]["buffers"]["belief_weights"].clone()
    td = env1.reset()
    for _ in range(5):  # env1's partial resets redraw its detectors in place
        td = env1.reset(td.set("_reset", torch.tensor([[True], [False], [True], [False]])))
    assert not torch.equal(det1.confidence, conf) or not torch.equal(det1.detector_kind, kind)
    assert torch.equal(det2.confidence, conf)
    assert torch.equal(det2.detector_kind, kind)
    assert torch.equal(env2.transform[2].state_dict()["_extra_state"]["buffers"]["belief_weights"], weights)


def test_detector_state_in_state_dict():
    det = EventDetector(PROPS, seed=0)
    det._reset(TensorDict({}, [3]), TensorDict({keys.LABELS: _labels(None, 3)}, [3]))
    det2 = EventDetector(PROPS, seed=5)
    det2.load_state_dict(det.state_dict())
    assert torch.equal(det2.confidence, det.confidence)
    labels = _labels("a", 64)
    conf = torch.full((64,), 0.95)
    assert torch.equal(det.detect(labels, conf), det2.detect(labels, conf))


# -- composability: the transforms on a gymnasium toy-text env ----------------------------------------------
FROZEN_PROPS = ("a", "b", "c", "d")
# FrozenLake 4x4 (no slip):     S F F F / F H F H / F F F H / H F F G   (states 0..15, row-major)
# actions: 0 left, 1 down, 2 right, 3 up


def make_frozenlake_belief_env(num_envs: int = 1, seed: int = 0) -> TransformedEnv:
    """FrozenLake with an LTL instruction under an uncertain event detector (README example).

    The labeling function puts the uncertain event "a or b" on state 2, c on state 14 and d on
    state 10; the task "F(a & F d) | F(b & F c)" asks for d after a, or c after b.
    """
    table = torch.zeros(16, len(FROZEN_PROPS), dtype=torch.bool)
    table[2, FROZEN_PROPS.index("a")] = True
    table[10, FROZEN_PROPS.index("d")] = True
    table[14, FROZEN_PROPS.index("c")] = True
    task = "F (a & F d) | F (b & F c)"
    # The transforms work on batched envs (labels are [B, P]): SerialEnv gives GymEnv a batch dimension
    # in-process. categorical_action_encoding=True makes GymEnv write the state (and the action) as an
    # index rather than a one-hot vector.
    base = SerialEnv(num_envs, lambda: GymEnv("FrozenLake-v1", is_slippery=False,
                                              categorical_action_encoding=True))
    return TransformedEnv(base, Compose(
        LabelingFunction(FROZEN_PROPS, table=table),  # observation (state index) -> labels
        EventDetector(FROZEN_PROPS, uncertain_groups=[("a", "b")], p_expert=1.0, seed=seed),
        QueryTurns(n_moves=None, noop_action=None),  # FrozenLake has no no-op: the agent moves on query steps
        BeliefProgression(FROZEN_PROPS, FixedTaskSampler([(task, task)]), seed=seed),
    ))


def test_frozenlake_specs():
    env = make_frozenlake_belief_env()
    check_env_specs(env)
    assert set(env.action_keys) == {keys.ACTION, keys.QUERY}


def test_frozenlake_scripted_rollout():
    env = make_frozenlake_belief_env()
    # move steps and query steps alternate; every step moves: right, right (query on 2), down, down (query on 10)
    script = iter([(2, 0), (2, 1), (1, 0), (1, 1)])

    def policy(td):
        a, q = next(script)
        td.set(keys.ACTION, torch.tensor([a]))
        td.set(keys.QUERY, torch.tensor([q]))
        return td

    roll = env.rollout(4, policy=policy)
    assert roll.batch_size == (1, 4)  # [B, T]
    nxt = roll["next"][0]  # env 0's 4 steps
    assert nxt["observation"].tolist() == [1, 2, 6, 10]
    assert nxt[keys.PHASE].tolist() == [1, 0, 1, 0]
    assert nxt[keys.QUERIED].tolist() == [False, True, False, True]
    assert nxt[keys.BELIEF_MASK][0].sum() == 1  # before any query: phi alone
    # after the query on the "a or b" state the belief has two branches
    assert nxt[keys.BELIEF_MASK][1].sum() == 2
    vocab = FormulaVocabulary(FROZEN_PROPS)
    got = {decode(nxt[keys.BELIEF_TOKENS][1, s], nxt[keys.BELIEF_PARENTS][1, s],
                  nxt[keys.BELIEF_EDGE_TYPES][1, s], vocab) for s in range(2)}
    task = parse("F (a & F d) | F (b & F c)")
    assert got == {progress(task, frozenset({"a"})), progress(task, frozenset({"b"}))}
    assert nxt[keys.BELIEF_WEIGHTS][1, :2].tolist() == pytest.approx([0.95, 0.05])  # sorted by belief
    # d completes the a-branch, which the truth (a) followed: reward 1 + r~
    assert nxt[keys.REWARD][:, 0].tolist() == pytest.approx([0.0, 0.0, 0.0, 1.4])
    assert nxt[keys.TERMINATED][:, 0].tolist() == [False, False, False, True]
    assert nxt[keys.SUCCESS][3] and nxt[keys.TRUTH_UNCERTAIN][3] and nxt[keys.COMPLETED_UNCERTAIN][3]


def test_labeling_function_table_and_fn():
    table = torch.zeros(5, 2, dtype=torch.bool)
    table[1, 0] = table[3, 1] = True
    lf = LabelingFunction(("x", "y"), table=table)
    idx = torch.tensor([0, 1, 3])
    assert lf.label(idx).tolist() == [[False, False], [True, False], [False, True]]
    onehot = torch.nn.functional.one_hot(idx, 5).float()
    assert torch.equal(lf.label(onehot), lf.label(idx))
    lf2 = LabelingFunction(("x", "y"), fn=lambda obs: torch.stack([obs == 1, obs == 3], -1))
    assert torch.equal(lf2.label(idx), lf.label(idx))
    with pytest.raises(ValueError):
        LabelingFunction(("x", "y"))
    with pytest.raises(ValueError):
        LabelingFunction(("x", "y"), table=torch.zeros(5, 3))


def test_labeling_function_int_one_hot():
    """GymEnv's default encoding of a Discrete observation is a one-hot int64 vector; the docstring
    promises one-hot observations are argmax-ed."""
    table = torch.zeros(5, 2, dtype=torch.bool)
    table[1, 0] = table[3, 1] = True
    lf = LabelingFunction(("x", "y"), table=table)
    idx = torch.tensor([0, 1, 3])
    onehot = torch.nn.functional.one_hot(idx, 5)  # int64, as GymEnv writes it
    assert torch.equal(lf.label(onehot), lf.label(idx))


def test_labeling_function_on_default_gymenv_encoding():
    """The same on a real GymEnv: FrozenLake with torchrl's default (one-hot) encoding."""
    table = torch.zeros(16, 2, dtype=torch.bool)
    table[1, 0] = True
    env = TransformedEnv(SerialEnv(1, lambda: GymEnv("FrozenLake-v1", is_slippery=False)),
                         LabelingFunction(("x", "y"), table=table))
    td = env.reset()
    assert td[keys.LABELS].shape == (1, 2)
    td.set("action", torch.nn.functional.one_hot(torch.tensor([2]), 4))  # right: state 0 -> 1
    nxt = env.step(td)["next"]
    assert nxt[keys.LABELS].tolist() == [[True, False]]


def test_transforms_without_detector():
    """BeliefProgression alone falls back to the labels (a perfect detector queried every step)."""
    table = torch.zeros(16, len(FROZEN_PROPS), dtype=torch.bool)
    table[1, FROZEN_PROPS.index("c")] = True
    table[2, FROZEN_PROPS.index("d")] = True
    base = SerialEnv(1, lambda: GymEnv("FrozenLake-v1", is_slippery=False, categorical_action_encoding=True))
    env = TransformedEnv(base, Compose(LabelingFunction(FROZEN_PROPS, table=table),
                                       BeliefProgression(FROZEN_PROPS, FixedTaskSampler([("F (c & F d)", "false")]))))
    check_env_specs(env)
    roll = env.rollout(2, policy=lambda td: td.set(keys.ACTION, torch.tensor([2])))
    assert roll["next", keys.REWARD][0, :, 0].tolist() == [0.0, 1.0]
    assert roll["next", keys.TERMINATED][0, :, 0].tolist() == [False, True]


# -- a wrong stack fails when it is built, with an error naming the fix (issue 10) --------------------------
ORDER = "EventDetector -> QueryTurns or QueryAsAction -> BeliefProgression"


def _base(num_envs=2):
    return GridLTLEnv(num_envs=num_envs, seed=0)


def test_query_transform_without_detector_fails_when_built():
    """Used to fail at the first step with "zeros_like(): ... NoneType"."""
    for query in (QueryTurns(), QueryAsAction()):
        with pytest.raises(ValueError) as e:
            TransformedEnv(_base(), Compose(query, BeliefProgression(PROPS)))
        msg = str(e.value)
        assert f"{type(query).__name__} reads 'detector_output'" in msg and "put an EventDetector before it" in msg
        assert ORDER in msg


@pytest.mark.parametrize("make, who, first", [
    (lambda: (EventDetector(PROPS), BeliefProgression(PROPS), QueryTurns()), "QueryTurns", "BeliefProgression"),
    (lambda: (EventDetector(PROPS), BeliefProgression(PROPS), QueryAsAction()), "QueryAsAction", "BeliefProgression"),
    (lambda: (BeliefProgression(PROPS), EventDetector(PROPS)), "EventDetector", "BeliefProgression"),
    (lambda: (EventDetector(PROPS), QueryTurns(), QueryTurns()), "QueryTurns", "query transform"),
])
def test_wrong_transform_order_fails_when_built(make, who, first):
    with pytest.raises(ValueError) as e:
        TransformedEnv(_base(), Compose(*make()))
    msg = str(e.value)
    assert msg.startswith(who) and first in msg and ORDER in msg


def test_wrong_order_fails_when_appended():
    env = TransformedEnv(_base(), Compose(EventDetector(PROPS), BeliefProgression(PROPS)))
    with pytest.raises(ValueError, match="QueryTurns must come before BeliefProgression"):
        env.append_transform(QueryTurns())
    # the right order, built one transform at a time, is accepted and passes the spec check
    env = TransformedEnv(_base(), EventDetector(PROPS))
    env.append_transform(QueryTurns())
    env.append_transform(BeliefProgression(PROPS, FixedTaskSampler([(TASK, TASK_U)])))
    check_env_specs(env)


def test_float_labels_fail_when_built():
    """Used to fail at the first step inside the detector with a bitwise_and error."""
    from torchrl.data import Unbounded
    from torchrl.envs.transforms import Transform

    class FloatLabels(Transform):  # a base env whose labeling function writes floats
        def _call(self, td):
            return td.set(keys.LABELS, td.get(keys.LABELS).float())

        def _reset(self, td, td_reset):
            return self._call(td_reset)

        def transform_observation_spec(self, spec):
            spec[keys.LABELS] = Unbounded(shape=spec[keys.LABELS].shape, dtype=torch.float32)
            return spec

    for later in (EventDetector(PROPS), BeliefProgression(PROPS)):
        with pytest.raises(ValueError) as e:
            TransformedEnv(_base(), Compose(FloatLabels(), later))
        msg = str(e.value)
        assert "'labels' must be bool [B, P]" in msg and "torch.float32" in msg and "write bool" in msg


def test_missing_labels_and_wrong_propositions_fail_when_built():
    # FrozenLake writes no labels: a LabelingFunction must come first
    base = SerialEnv(1, lambda: GymEnv("FrozenLake-v1", is_slippery=False, categorical_action_encoding=True))
    with pytest.raises(ValueError, match="EventDetector reads 'labels'.*put a LabelingFunction"):
        TransformedEnv(base, EventDetector(FROZEN_PROPS))
    with pytest.raises(ValueError, match="EventDetector has 5 propositions, but 'labels' has 12 columns"):
        TransformedEnv(_base(), EventDetector(PROPS[:5]))


@pytest.mark.parametrize("query, message", [
    (lambda: QueryTurns(n_moves=4, noop_action=7), r"QueryTurns\(n_moves=4, noop_action=7\) does not fit the base "
                                                   r"env's 5 actions \(0\.\.4\).*n_moves=None and noop_action=None"),
    (lambda: QueryTurns(n_moves=6, noop_action=4), r"QueryTurns\(n_moves=6, noop_action=4\) does not fit"),
    (lambda: QueryAsAction(n_moves=6, noop_action=4), r"QueryAsAction\(n_moves=6, noop_action=4\) does not fit the "
                                                      r"base env's 5 actions"),
    (lambda: QueryAsAction(n_moves=4, noop_action=5), r"noop_action the one that leaves the agent in place \(< 5\)"),
])
def test_moves_and_noop_must_fit_the_base_action_spec(query, message):
    with pytest.raises(ValueError, match=message):
        TransformedEnv(_base(), Compose(EventDetector(PROPS), query(), BeliefProgression(PROPS)))


def test_noop_replacement_needs_a_categorical_action():
    table = torch.zeros(16, len(FROZEN_PROPS), dtype=torch.bool)
    base = SerialEnv(1, lambda: GymEnv("FrozenLake-v1", is_slippery=False))  # one-hot actions
    with pytest.raises(ValueError, match=r"must be Categorical.*has OneHot.*categorical_action_encoding=True"):
        TransformedEnv(base, Compose(LabelingFunction(FROZEN_PROPS, table=table), EventDetector(FROZEN_PROPS),
                                     QueryTurns(n_moves=3, noop_action=0)))
    with pytest.raises(ValueError, match=r"QueryAsAction needs n_moves and noop_action"):
        QueryAsAction(n_moves=None, noop_action=None)


def test_max_nodes_is_checked_against_the_task_sampler():
    """env.max_nodes=34 used to pass and crash when a depth-4 task (35 nodes) was drawn."""
    with pytest.raises(ValueError) as e:
        make_grid_env(2, "ours", 0, max_nodes=34)
    msg = str(e.value)
    assert "max_nodes=34 is too small for the task sampler GridTaskSampler" in msg and "35 nodes" in msg
    assert "pass max_nodes=35 or more" in msg
    check_env_specs(make_grid_env(2, "ours", 0, max_nodes=35))
    # progression grows until chains: 79 nodes for LTL2Action's Until_1_3_1_2, more than the default 64
    with pytest.raises(ValueError, match=r"UntilTaskSampler: its largest formula .* has 79 nodes"):
        make_grid_env(1, "ours", 0, task_sampler="Until_1_3_1_2")


@pytest.mark.parametrize("method", ["ours", "ltl2action", "regular_query", "query_action"])
def test_transforms_declare_every_key_they_write(method):
    """What the stack adds to the base env's output is exactly covered by the transforms' out_keys."""
    from laqbl_rl.envs import make_grid_env

    env = make_grid_env(3, method, 0)
    base_next = set(env.base_env.rand_step(env.base_env.reset()).get("next").keys())
    td = env.rand_step(env.reset())
    written = set(td.get("next").keys()) - base_next
    declared = {k for t in env.transform for k in t.out_keys}
    assert written <= declared, written - declared


def test_belief_transform_of_finds_the_stacks_belief_or_names_who_needs_one():
    env = make_grid_env(2, "ours", seed=0)
    found = belief_transform_of(env)
    assert isinstance(found, BeliefProgression) and found is next(t for t in env.transform
                                                                  if isinstance(t, BeliefProgression))
    bare = TransformedEnv(_base(), Compose(EventDetector(PROPS)))
    assert belief_transform_of(bare) is None and belief_transform_of(_base()) is None
    with pytest.raises(ValueError, match="ScriptedPolicy needs an env stack with a BeliefProgression"):
        belief_transform_of(bare, needed_by="ScriptedPolicy")
