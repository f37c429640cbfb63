"""Task samplers: the paper's grid task space (Section V.B.1), the six until tasks of Section V.A, and
LTL2Action's ``Until_a_b_c_d`` / ``Eventually_a_b_c_d`` samplers.

A sampler is called with a :class:`random.Random` and returns a :class:`Task`: the formula and, where
the task has one, the *uncertain disjunction* (the disjunct whose first events lie on the uncertain
cell), which the r~ bonus and the reactivity metric need.

The samplers here also report ``max_formula_size()``: the node count of the largest formula a belief over
their tasks can hold (a task, or what progression makes of one; exact or an upper bound, as each says),
which ``BeliefProgression`` and the training config check ``max_nodes`` against when they are built.
Progression can make a formula *larger* than the task (until chains: :func:`max_progression_size`).
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import comb, perm

from .formula import FALSE, Formula, conj, disj, eventually, neg, prop, until
from .progression import progress
from .syntax import parse

__all__ = [
    "SECTION_VA_TASKS",
    "EventuallyTaskSampler",
    "FixedTaskSampler",
    "FIG4_TASKS",
    "FIG5_TASK",
    "GridTaskSampler",
    "Task",
    "TaskSubsetSampler",
    "TaskSampler",
    "UntilTaskSampler",
    "make_sampler",
    "parse_subset_spec",
    "max_progression_size",
    "parse_depth",
]


@dataclass(frozen=True)
class Task:
    """A sampled instruction.

    Attributes:
        formula: the LTL instruction phi.
        uncertain: the uncertain disjunction (a subformula of ``formula``), or ``FALSE`` if the task has
            none; the environment pays r~ when the truth completes it (paper Section V.B.1).
    """

    formula: Formula
    uncertain: Formula = FALSE


TaskSampler = Callable[[random.Random], Task]


def sequence(props: Sequence[str]) -> Formula:
    """``F(p1 & F(p2 & ... F pn))``: visit ``props`` in order (an eventually-sequence)."""
    f = eventually(prop(props[-1]))
    for p in reversed(props[:-1]):
        f = eventually(conj(prop(p), f))
    return f


def parse_depth(depth) -> tuple[int, int]:
    """``3`` -> (3, 3); ``"2-4"`` -> (2, 4); ``(2, 4)`` -> (2, 4)."""
    try:
        if isinstance(depth, str):
            lo, _, hi = depth.partition("-")
            lo, hi = int(lo), int(hi or lo)
        elif isinstance(depth, int):
            lo = hi = depth
        else:
            lo, hi = (int(x) for x in depth)
    except (TypeError, ValueError):
        raise ValueError(f"depth must be an int, 'lo-hi' or (lo, hi); got {depth!r}") from None
    if not 1 <= lo <= hi:
        raise ValueError(f"depth range must satisfy 1 <= lo <= hi, got {lo}-{hi}")
    return lo, hi


def max_progression_size(formula: Formula, limit: int = 200_000) -> int:
    """Node count of the largest formula that progression reaches from ``formula`` (itself included), step
    after step, with at most one proposition true per step (``sigma^p = {p}`` or the empty set: the steps of
    the belief update, paper Eq. 2). A belief over the task holds only such formulas, so this is the
    ``max_nodes`` (N) its graphs need. It can exceed ``formula.size``: ``!a U (b & (!c U d))`` (9 nodes)
    progressed by ``b`` is ``!c U d | !a U (b & (!c U d))`` (14). Explores every reachable formula (memoised
    progression); raises ``ValueError`` if there are more than ``limit``.
    """
    steps = [frozenset()] + [frozenset((p,)) for p in sorted(formula.props)]
    seen = {formula}
    todo = [formula]
    best = formula.size
    while todo:
        f = todo.pop()
        for sigma in steps:
            g = progress(f, sigma)
            if g not in seen:
                seen.add(g)
                todo.append(g)
                best = max(best, g.size)
        if len(seen) > limit:
            raise ValueError(f"more than {limit} formulas are reachable by progression from {formula}: "
                             "cannot bound the size of its belief's formulas")
    return best


def _top_disjuncts(f: Formula) -> list[Formula]:
    """The operands of ``f``'s outermost ``|``s (``[f]`` if it is no disjunction), left to right."""
    out, stack = [], [f]
    while stack:
        g = stack.pop()
        if g.op == "or":
            stack.extend(reversed(g.args))
        else:
            out.append(g)
    return out


def _is_subsequence(short: Sequence[str], long: Sequence[str]) -> bool:
    it = iter(long)
    return all(p in it for p in short)


class GridTaskSampler:
    """The paper's grid task space (Section V.B.1).

    ``phi = (F(a & S_a) | F(b & S_b)) | S_c`` or ``S_c | (F(a & S_a) | F(b & S_b))`` (side drawn
    uniformly): a disjunction of three eventually-sequences. The *uncertain disjunction*
    ``F(a & S_a) | F(b & S_b)`` holds the two sequences that start at the ab cell; the third ``S_c``
    uses neither ``a`` nor ``b``. A sequence's *depth* is its number of propositions, drawn
    independently for each of the three sequences from ``depth`` (paper: 2..4 for training, 5 for the
    out-of-distribution test). ``S_c`` is drawn first from ``others`` (default c..l), distinct
    propositions; the tails of the two uncertain sequences are drawn from the remaining ones (distinct
    within a tail; the two tails may share propositions, but neither tail is a subsequence of the
    other). These constraints are what make the three traces of Fig. 4 separate: completing ``S_c``
    never completes a branch of the uncertain disjunction by accident, following the ``a`` branch
    never also completes the ``b`` branch (a subsequence would: ``F(a & F d) | F(b & F d)`` leaves no
    uncertainty after the ab cell), and no disjunct is absorbed by another in simplification. So the
    depth is at most ``(len(others) + 1) // 2`` (5 for c..l).

    Size of the space (:meth:`count`): with ``n = len(others)``, depths ``D`` and ``L = {d - 1 : d in D}``,
    ``2 * sum_{c in D} P(n, c) * G(n - c)`` where ``G(m)`` counts ordered tail pairs from ``m``
    propositions, ``G(m) = T(m)**2 - 2 * sum_{k <= l in L} P(m, l) * C(l, k) + sum_{l in L} P(m, l)``
    (all pairs, minus those where one tail is a subsequence of the other), ``T(m) = sum_{l in L} P(m, l)``,
    ``P(n, k) = n!/(n-k)!``. For the defaults (n=10, D=2..4) that is 348,324,480 distinct formulas, and
    863,654,400 at depth 5. (The paper states "over 197 million" without saying how it counts.)
    """

    def __init__(self, depth="2-4", uncertain=("a", "b"), others: Sequence[str] = tuple("cdefghijkl")):
        self.depth = parse_depth(depth)
        self.uncertain_props = tuple(uncertain)
        self.others = tuple(others)
        if len(self.uncertain_props) != 2:
            raise ValueError(f"uncertain must name exactly two propositions, got {uncertain!r}")
        clash = set(self.uncertain_props) & set(self.others)
        if clash:
            raise ValueError(f"the other propositions must not include the uncertain ones: {sorted(clash)}")
        limit = (len(self.others) + 1) // 2
        if self.depth[1] > limit:
            raise ValueError(
                f"depth {self.depth[1]} is more than this task space can make with {len(self.others)} other "
                f"propositions ({self.others}): the third sequence and the uncertain tails need disjoint "
                f"propositions, so the depth must be <= {limit}"
            )
        if self.depth[0] < 2:
            raise ValueError(f"a grid task sequence has depth >= 2 (the ab event then more), got {depth!r}")

    def __call__(self, rng: random.Random) -> Task:
        lo, hi = self.depth
        pa, pb = self.uncertain_props
        third = rng.sample(self.others, rng.randint(lo, hi))
        rest = [p for p in self.others if p not in third]
        tail_a = rng.sample(rest, rng.randint(lo, hi) - 1)
        while True:
            tail_b = rng.sample(rest, rng.randint(lo, hi) - 1)
            if not (_is_subsequence(tail_a, tail_b) or _is_subsequence(tail_b, tail_a)):
                break
        seq_a = sequence([pa, *tail_a])
        seq_b = sequence([pb, *tail_b])
        seq_c = sequence(third)
        unc = disj(seq_a, seq_b)
        formula = disj(unc, seq_c) if rng.random() < 0.5 else disj(seq_c, unc)
        return Task(formula, unc)

    def count(self) -> int:
        """Number of distinct formulas this sampler can produce (formula in the class docstring)."""
        n = len(self.others)
        depths = range(self.depth[0], self.depth[1] + 1)
        tails = [d - 1 for d in depths]

        def pairs(m: int) -> int:
            total = sum(perm(m, t) for t in tails) ** 2
            sub = sum(perm(m, long) * comb(long, short) for long in tails for short in tails if short <= long)
            same = sum(perm(m, t) for t in tails)
            return total - 2 * sub + same

        return 2 * sum(perm(n, c) * pairs(n - c) for c in depths)

    def max_formula_size(self) -> int:
        """Nodes of the largest formula a belief over these tasks holds (exact): the task with all three
        sequences at the largest depth d, ``3 * (3d - 1) + 2`` (a sequence of depth d has 3d - 1 nodes);
        35 for depth 2..4, 44 for 5. Progression never makes these formulas larger: a sequence ``F(p & S)``
        progressed by ``p`` is ``S`` (``S | F(p & S)``, the second disjunct absorbed), by anything else it
        stays, so each disjunct only shrinks (tests check this by exploring every progression)."""
        return 9 * self.depth[1] - 1


#: Six fixed tasks with until operators for the Section V.A experiment. The paper shows its six tasks
#: only in a figure (Fig. 5b) whose content is not in the source we have; these follow its description
#: (each uses the ab cell and an until operator), and each lists its uncertain disjunction (or none).
SECTION_VA_TASKS: tuple[tuple[str, str], ...] = (
    ("(!c U a) & F d | (!c U b) & F e", "(!c U a) & F d | (!c U b) & F e"),
    ("!d U (a & F c) | !e U (b & F f)", "!d U (a & F c) | !e U (b & F f)"),
    ("F (a & F g) | F (b & F h) | !i U j", "F (a & F g) | F (b & F h)"),
    ("!a U c", "false"),
    ("!b U (d & F e)", "false"),
    ("F (a & (!k U l)) | F (b & (!l U k))", "F (a & (!k U l)) | F (b & (!l U k))"),
)


class _TaskChoice:
    """A choice among the fixed tuple ``self.tasks`` at every episode (what FixedTaskSampler and
    TaskSubsetSampler share): uniform (``rng.choice``, the draws of earlier versions) until
    :meth:`set_weights` gives the tasks weights (a trainer's task priority,
    :mod:`laqbl_rl.training.task_priority`), then in proportion to them (``rng.choices``)."""

    tasks: tuple[Task, ...]
    weights: tuple[float, ...] | None = None  #: per task, in the order of ``tasks``; None: uniform

    def __call__(self, rng: random.Random) -> Task:
        return self.tasks[self.draw_index(rng)]

    def draw_index(self, rng: random.Random) -> int:
        """The index in ``tasks`` of the next episode's task (``__call__`` draws the same way)."""
        if self.weights is None:
            return rng.choice(range(len(self.tasks)))  # the draw of rng.choice(self.tasks)
        return rng.choices(range(len(self.tasks)), weights=self.weights)[0]

    def set_weights(self, weights: Sequence[float] | None) -> None:
        """Draw task ``k`` with probability ``weights[k] / sum(weights)`` from now on (``None``: uniform again).
        One finite weight >= 0 per task, not all 0; anything else raises ``ValueError``."""
        if weights is None:
            self.weights = None
            return
        w = tuple(float(x) for x in weights)
        if len(w) != len(self.tasks):
            raise ValueError(f"set_weights: {len(w)} weights for {len(self.tasks)} tasks; give one per task, in "
                             f"the order of the sampler's tasks")
        if not all(math.isfinite(x) and x >= 0.0 for x in w) or sum(w) <= 0.0:
            raise ValueError(f"set_weights: weights must be finite, >= 0 and not all 0, got {list(w)}")
        self.weights = w

    def count(self) -> int:
        return len(set(t.formula for t in self.tasks))

    def max_formula_size(self) -> int:
        """Exact: :func:`max_progression_size` over the tasks (computed once)."""
        return _cached_max_size(self, self.tasks)


class FixedTaskSampler(_TaskChoice):
    """Uniform choice among fixed tasks.

    Args:
        tasks: ``(formula, uncertain)`` pairs, LTL text (or :class:`Formula`): the instruction, and its
            *uncertain disjunct*: the part of the formula whose completion by the truth pays the bonus r~
            (paper Section V.B.1) and counts as reactivity. It is ``"false"`` when the task has none, else
            one of the formula's top-level disjuncts (the operands of its outermost ``|``) or a disjunction
            of several of them, the whole formula included: ``("F (a & F e) | F (b & F d) | F (l & F c)",
            "F (a & F e) | F (b & F d)")`` (:data:`FIG5_TASK`; also :data:`SECTION_VA_TASKS`). Anything
            else raises ``ValueError``.
    """

    def __init__(self, tasks: Sequence[tuple[str, str]] = SECTION_VA_TASKS):
        self.tasks = tuple(_fixed_task(i, pair) for i, pair in enumerate(tasks))
        if not self.tasks:
            raise ValueError("FixedTaskSampler needs at least one task")



def _fixed_task(i: int, pair) -> Task:
    """Task ``i`` of :class:`FixedTaskSampler` from its ``(formula, uncertain)`` pair, checked."""
    how = ("each task is a (formula, uncertain disjunct) pair, e.g. ('F (a & F c) | F (b & F d) | F e', "
           "'F (a & F c) | F (b & F d)'), or (formula, 'false') for a task without one")
    if isinstance(pair, (str, Formula)) or not hasattr(pair, "__len__") or len(pair) != 2:
        raise ValueError(f"FixedTaskSampler: task {i} is {pair!r}; {how}")
    formula, uncertain = (x if isinstance(x, Formula) else parse(x) for x in pair)
    if uncertain is FALSE:
        return Task(formula, uncertain)
    disjuncts = _top_disjuncts(formula)
    stray = [d for d in _top_disjuncts(uncertain) if d not in disjuncts]
    if stray:
        raise ValueError(
            f"FixedTaskSampler: task {i}'s uncertain disjunct {str(uncertain)!r} is not part of its formula "
            f"{str(formula)!r} (not among its top-level disjuncts: {', '.join(repr(str(d)) for d in stray)}): give "
            f"'false' (no uncertain disjunct), one of the formula's top-level disjuncts "
            f"({', '.join(repr(str(d)) for d in disjuncts)}) or a disjunction of several of them"
        )
    return Task(formula, uncertain)


def _cached_max_size(sampler, tasks: Sequence[Task]) -> int:
    """:func:`max_progression_size` over the distinct formulas of ``tasks``, remembered on ``sampler``."""
    size = sampler.__dict__.get("_max_formula_size")
    if size is None:
        size = max(max_progression_size(f) for f in {t.formula: None for t in tasks})
        sampler.__dict__["_max_formula_size"] = size
    return size


#: The six until tasks of the paper's Fig. 4 experiment (Section V.A): sampler id ``fig4`` (the same
#: tasks as ``section_va``, named after the figure as ``fig5`` is).
FIG4_TASKS: tuple[tuple[str, str], ...] = SECTION_VA_TASKS

#: The paper's Fig. 5 task (the policy maps), with its uncertain disjunction: the ladder's first rung.
FIG5_TASK: tuple[str, str] = ("F (a & F e) | F (b & F d) | F (l & F c)", "F (a & F e) | F (b & F d)")


class TaskSubsetSampler(_TaskChoice):
    """``n`` tasks drawn once from ``base`` (with ``random.Random(seed)``, so the set is a function of
    ``n`` and ``seed``), then a uniform choice among them at every episode: the middle rungs of the
    learning ladder (README, "The ladder"), between one fixed task and the whole space."""

    def __init__(self, base: TaskSampler, n: int, seed: int = 0, only: int | None = None):
        if n < 1:
            raise ValueError(f"a task subset needs n >= 1 tasks, got {n}")
        if only is not None and not 0 <= only < n:
            raise ValueError(f"task {only} of a subset of {n} tasks: choose 0 .. {n - 1}")
        draw = random.Random(seed)
        self.tasks = tuple(base(draw) for _ in range(int(n)))
        if only is not None:  # one member of the subset alone (a per-task diagnostic of a subset's agent)
            self.tasks = (self.tasks[only],)



class UntilTaskSampler:
    """LTL2Action's ``Until_<min_levels>_<max_levels>_<min_conj>_<max_conj>``: a conjunction of until
    chains, each level avoiding one proposition until reaching the next, e.g. level 2:
    ``!a U (b & (!c U d))``. Propositions are all distinct."""

    def __init__(self, propositions, min_levels=1, max_levels=2, min_conjunctions=1, max_conjunctions=2):
        self.propositions = tuple(propositions)
        self.levels = (int(min_levels), int(max_levels))
        self.conjunctions = (int(min_conjunctions), int(max_conjunctions))
        need = 2 * self.levels[1] * self.conjunctions[1]
        if need > len(self.propositions):
            raise ValueError(f"Until sampler needs {need} propositions, the domain has {len(self.propositions)}")

    def __call__(self, rng: random.Random) -> Task:
        n_conj = rng.randint(*self.conjunctions)
        p = rng.sample(self.propositions, 2 * self.levels[1] * n_conj)
        f, b = None, 0
        for _ in range(n_conj):
            task = until(neg(prop(p[b])), prop(p[b + 1]))
            b += 2
            for _ in range(1, rng.randint(*self.levels)):
                task = until(neg(prop(p[b])), conj(prop(p[b + 1]), task))
                b += 2
            f = task if f is None else conj(task, f)
        return Task(f)

    def max_formula_size(self) -> int:
        """Nodes of the largest formula a belief over these tasks holds (exact for the largest tasks).

        Progression *grows* until chains: ``!a U (b & phi)`` progressed by ``b`` is ``phi | !a U (b & phi)``,
        and the simplifier does not merge the repeated disjuncts that later steps make, so a chain of k
        levels (5k - 1 nodes) reaches larger formulas (k = 3: 39 nodes from 14). The chains of a task use
        distinct propositions, so each progresses on its own: the bound is the largest size one chain
        reaches (:func:`max_progression_size` of a chain of each level count) times the most chains, plus
        their ``&`` nodes (``Until_1_3_1_2``: 2 * 39 + 1 = 79)."""
        size = self.__dict__.get("_max_formula_size")
        if size is None:
            p = self.propositions
            chain = 0
            for levels in range(self.levels[0], self.levels[1] + 1):
                f, b = until(neg(prop(p[0])), prop(p[1])), 2  # as __call__ builds one chain
                for _ in range(1, levels):
                    f, b = until(neg(prop(p[b])), conj(prop(p[b + 1]), f)), b + 2
                chain = max(chain, max_progression_size(f))
            n = self.conjunctions[1]
            size = self.__dict__["_max_formula_size"] = n * chain + n - 1
        return size


class EventuallyTaskSampler:
    """LTL2Action's ``Eventually_<min_levels>_<max_levels>_<min_conj>_<max_conj>``: a conjunction of
    eventually-sequences; each step is one proposition or, with probability 1/4, a disjunction of two;
    consecutive steps never share a proposition."""

    def __init__(self, propositions, min_levels=1, max_levels=5, min_conjunctions=1, max_conjunctions=4):
        self.propositions = tuple(propositions)
        self.levels = (int(min_levels), int(max_levels))
        self.conjunctions = (int(min_conjunctions), int(max_conjunctions))
        if len(self.propositions) < 4:
            raise ValueError("Eventually sampler needs at least 4 propositions")

    def _step(self, names) -> Formula:
        return prop(names[0]) if len(names) == 1 else disj(prop(names[0]), prop(names[1]))

    def __call__(self, rng: random.Random) -> Task:
        f = None
        for _ in range(rng.randint(*self.conjunctions)):
            steps, last = [], ()
            for _ in range(rng.randint(*self.levels)):
                population = [p for p in self.propositions if p not in last]
                last = tuple(rng.sample(population, 2 if rng.random() < 0.25 else 1))
                steps.append(last)
            seq = eventually(self._step(steps[-1]))
            for s in reversed(steps[:-1]):
                seq = eventually(conj(self._step(s), seq))
            f = seq if f is None else conj(seq, f)
        return Task(f)

    def max_formula_size(self) -> int:
        """An upper bound: the largest task, every step a disjunction of two (3 nodes), ``5 * L * C - 1``
        for ``L`` steps in each of ``C`` sequences (a sequence of L steps has 5L - 1 nodes). Progression
        never makes these formulas larger: a sequence advances by one step (``F(s & S)`` progressed by a
        proposition of ``s`` is ``S``; consecutive steps share none) or stays, and so does each operand of
        the conjunction (tests check this by exploring every progression of sampled tasks)."""
        return 5 * self.levels[1] * self.conjunctions[1] - 1


def parse_subset_spec(spec: str) -> tuple[int, int | None] | None:
    """``(n, k)`` of the id ``grid_subset_<n>@<k>``, ``(n, None)`` of ``grid_subset_<n>``, None of any other id."""
    match = re.fullmatch(r"grid_subset_(\d+)(?:@(\d+))?", spec)
    if match is None:
        return None
    return int(match.group(1)), None if match.group(2) is None else int(match.group(2))


def make_sampler(spec: str, propositions: Sequence[str] = tuple("abcdefghijkl"), depth="2-4") -> TaskSampler:
    """Build a sampler by id: ``grid`` (paper V.B, uses ``depth``), ``section_va``, ``fig4`` (the same six
    until tasks, for the paper's Fig. 4), ``fig5`` (the one task of the paper's Fig. 5), ``grid_subset_<n>``
    (``n`` fixed tasks of the grid space at ``depth``; the first ``m`` of them are ``grid_subset_<m>``'s),
    ``grid_subset_<n>@<k>`` (the ``k``-th of those tasks alone, ``0 <= k < n``: a per-task diagnostic),
    ``Until_1_3_1_2``, ``Eventually_1_5_1_4`` (LTL2Action's ids: min/max levels, min/max conjunctions)."""
    name, *args = spec.split("_")
    try:
        if spec == "grid":
            others = [p for p in propositions if p not in ("a", "b")]
            return GridTaskSampler(depth=depth, others=others)
        if spec == "fig5":
            return FixedTaskSampler((FIG5_TASK,))
        if spec == "fig4":  # the Fig. 4 experiment (Section V.A): its six until tasks
            return FixedTaskSampler(FIG4_TASKS)
        subset = parse_subset_spec(spec)
        if subset is not None:
            others = [p for p in propositions if p not in ("a", "b")]
            return TaskSubsetSampler(GridTaskSampler(depth=depth, others=others), subset[0], only=subset[1])
        if spec == "section_va":
            return FixedTaskSampler()
        if name in ("Until", "UntilTasks") and len(args) == 4:
            return UntilTaskSampler(propositions, *map(int, args))
        if name == "Eventually" and len(args) == 4:
            return EventuallyTaskSampler(propositions, *map(int, args))
    except ValueError as e:
        raise ValueError(f"cannot build task sampler {spec!r}: {e}") from None
    raise ValueError(
        f"unknown task sampler {spec!r}; known: 'grid', 'section_va', 'fig4', 'fig5', 'grid_subset_<n>', "
        "'grid_subset_<n>@<k>', 'Until_a_b_c_d', 'Eventually_a_b_c_d'"
    )
