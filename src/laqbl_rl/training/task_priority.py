"""Task priority (beyond the paper, a training aid for issue #8; README "Task priority"): on a fixed set of
tasks (``grid_subset_<n>``), draw each episode's task in proportion to how little the agent's choice after an
ab reading follows that reading on it, so that training spends its episodes where the reactive choice is
still missing (prioritised level replay, Jiang, Grefenstette and Rocktaeschel 2021, with a score of the
behaviour the paper asks for instead of a value loss).

Why: on 16 tasks the agent reacts on some tasks and always goes through on others, and which ones follows
the reading-blind difference ``through - switch`` of the task's objective (docs/reactivity_log.md, "The
discount from the start"). A uniform draw gives the tasks it already reacts on as many episodes as those it
does not.

**The score of task k.** From the training episodes that queried an ab cell (the belief received the
reading) and had no guided move after it (:mod:`laqbl_rl.training.guided`: a guided switch is the
script's choice, not the agent's), per detector kind ``d`` (Expert, Beginner), decayed counts

    A_kd <- delta A_kd + (new such episodes),   S_kd <- delta S_kd + (new ones that switched),

with ``delta = 1 - 1 / window`` per update (an effective window of ``window`` updates). A switched
episode completed, in the belief, a disjunct other than the uncertain one (the metric table's
``<kind>/switched_after_ab``). With the switch shares ``q_kd = S_kd / A_kd`` (0 where ``A_kd = 0``) and
``n_k = min(A_k,Expert, A_k,Beginner)``, the reactive gap of task k is

    gap_k = (q_k,Beginner - q_k,Expert) * n_k / (n_k + m),

about 1 for an agent that switches after a Beginner reading and never after an Expert's, 0 for one whose
choice ignores the reading. The factor shrinks the gap of a task with few episodes of either kind towards 0,
"not reacting yet", by ``m`` pseudo-episodes (``prior_episodes``): a task whose choice is not measured
keeps a full score, as unseen levels do in prioritised level replay. (A prior on each share instead, e.g.
``(S + 1/2) / (A + 1)``, gives a task whose Beginner episodes are all guided, a long switch under backward
guides at L = 24, a Beginner share of 1/2 and so a large gap; on 16 tasks it gave the lowest weight of all to
a task that always goes through: docs/reactivity_log.md, "Tasks drawn by their gap".)

**The weights** (:func:`priority_weights`), with ``s_k = max(1 - clip(gap_k, 0, 1), eps)``:

    P(k) = rho / n + (1 - rho) s_k^(1/T) / sum_j s_j^(1/T),

``T`` the temperature (small: the draw concentrates on the tasks with the smallest gap; large: nearly
uniform), ``rho`` the share drawn uniformly, so that every task keeps at least ``rho / n`` of the episodes
and its gap stays measured. All gaps equal (at the start, every gap 0): uniform.

The trainer (``collector.task_priority_temperature``; needs ``collector.async_collection=false``, since it
sets the weights on the sampler of the env it collects with) updates the counts after every batch and, from
``collector.task_priority_start`` frames on, sets ``P`` on the env's task sampler
(:meth:`~laqbl_rl.ltl.samplers.TaskSubsetSampler.set_weights`) for the episodes reset from then on.
Evaluation draws uniformly: it builds its env from the config, and the weights live only in the trainer
(and in its checkpoint, so that a resumed run goes on with its counts).
"""

from __future__ import annotations

import torch

from .. import keys
from ..transforms.event_detector import BEGINNER, EXPERT
from .guided import GUIDED

__all__ = ["TaskPriority", "priority_weights"]

_EPS = 1e-3  #: the smallest score s_k: a task whose gap reached 1 keeps a little more than rho / n


def priority_weights(gap: torch.Tensor, temperature: float, uniform: float) -> torch.Tensor:
    """``P`` of the module docstring: ``rho / n + (1 - rho) s^(1/T) / sum(s^(1/T))``, ``s = max(1 - clip(gap,
    0, 1), eps)``, for ``gap`` [n] (float), ``temperature`` T > 0 and ``uniform`` rho in [0, 1]."""
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    if not 0.0 <= uniform <= 1.0:
        raise ValueError(f"uniform (the share of episodes drawn uniformly) must be in [0, 1], got {uniform}")
    s = (1.0 - gap.double().clamp(0.0, 1.0)).clamp(min=_EPS)
    # in logs: s^(1/T) under- or overflows for small T; softmax of log(s) / T is the same ratio
    p = torch.softmax(torch.log(s) / temperature, dim=0)
    return uniform / gap.numel() + (1.0 - uniform) * p


class TaskPriority:
    """The decayed switch counts per task and detector kind, the gaps and the weights (module docstring).

    Args:
        n_tasks: the sampler's fixed tasks (``task_index`` 0 .. n_tasks - 1).
        num_envs: B, the batch's envs (each env's guided flag runs across batches).
        temperature, uniform: T and rho of :func:`priority_weights`.
        window: the decay's effective window in updates (``delta = 1 - 1 / window``; 1: this batch only).
        prior_episodes: m, the pseudo-episodes that shrink a sparsely measured task's gap towards 0.
    """

    def __init__(self, n_tasks: int, num_envs: int, temperature: float, uniform: float = 0.2, window: int = 50,
                 prior_episodes: float = 5.0):
        if n_tasks < 2:
            raise ValueError(f"a task priority needs at least 2 tasks to weigh, got {n_tasks}")
        if window < 1:
            raise ValueError(f"window (updates) must be >= 1, got {window}")
        if not prior_episodes >= 0:
            raise ValueError(f"prior_episodes (m) must be >= 0, got {prior_episodes}")
        priority_weights(torch.zeros(n_tasks), temperature, uniform)  # checks T and rho
        self.n_tasks, self.num_envs = int(n_tasks), int(num_envs)
        self.temperature, self.uniform, self.window = float(temperature), float(uniform), int(window)
        self.prior_episodes = float(prior_episodes)
        #: [task, kind (0 Expert, 1 Beginner), (ab episodes A, switched S)], decayed
        self.counts = torch.zeros(self.n_tasks, 2, 2, dtype=torch.float64)
        self._guided_after_ab = torch.zeros(self.num_envs, dtype=torch.bool)  # per env, this episode so far

    def update(self, batch) -> None:
        """Decay the counts, then add the episodes that ended in ``batch`` ([B, T], time last, as the collector
        gives it; ``task_index`` from :class:`~laqbl_rl.transforms.BeliefProgression`)."""
        nxt = batch.get("next")
        task = nxt.get(keys.TASK_INDEX)
        if bool((task < 0).any()) or bool((task >= self.n_tasks).any()):
            raise ValueError(f"task priority over {self.n_tasks} tasks got task_index outside 0..{self.n_tasks - 1}: "
                             "the env's task sampler must be the fixed-task sampler the priority was built for")
        done = nxt.get(keys.DONE).reshape(batch.shape)
        guided = batch.get(GUIDED, None)
        ab_before = batch.get(keys.UNCERTAIN_QUERY_COUNT).reshape(batch.shape) > 0  # a reading before this move
        guided = (torch.zeros(batch.shape, dtype=torch.bool) if guided is None
                  else guided.reshape(batch.shape).bool() & ab_before)
        kind = nxt.get(keys.DETECTOR_KIND).reshape(batch.shape)
        ab = nxt.get(keys.UNCERTAIN_QUERY_COUNT).reshape(batch.shape) > 0
        decided = (nxt.get(keys.TERMINATED).reshape(batch.shape) & ~nxt.get(keys.QUERY_FAILED).reshape(batch.shape))
        switched = decided & ~nxt.get(keys.COMPLETED_UNCERTAIN).reshape(batch.shape)
        task = task.reshape(batch.shape)
        self.counts *= 1.0 - 1.0 / self.window
        g = self._guided_after_ab
        for t in range(batch.shape[-1]):
            g |= guided[:, t]
            end = done[:, t]
            if not end.any():
                continue
            for code, col in ((EXPERT, 0), (BEGINNER, 1)):
                rows = end & ab[:, t] & ~g & (kind[:, t] == code)
                if rows.any():
                    k = task[rows, t]
                    self.counts[:, col, 0].index_add_(0, k, torch.ones(k.numel(), dtype=torch.float64))
                    self.counts[:, col, 1].index_add_(0, k, switched[rows, t].double())
            g[end] = False

    @property
    def gap(self) -> torch.Tensor:
        """``gap_k`` [n] (float64): the Beginner switch share minus the Expert's, shrunk by ``n / (n + m)``."""
        a, s = self.counts[..., 0], self.counts[..., 1]
        q = torch.where(a > 0, s / a.clamp(min=1e-12), torch.zeros_like(a))
        n = a.min(dim=1).values
        shrink = n / (n + self.prior_episodes) if self.prior_episodes > 0 else (n > 0).double()
        return (q[:, 1] - q[:, 0]) * shrink

    @property
    def weights(self) -> torch.Tensor:
        """``P`` [n] (float64), sums to 1."""
        return priority_weights(self.gap, self.temperature, self.uniform)

    def state_dict(self) -> dict:
        return {"counts": self.counts.clone(), "guided_after_ab": self._guided_after_ab.clone()}

    def load_state_dict(self, state: dict) -> None:
        counts = state["counts"]
        if tuple(counts.shape) != tuple(self.counts.shape):
            raise ValueError(f"task priority state has counts of shape {tuple(counts.shape)}, this run's are "
                             f"{tuple(self.counts.shape)} (another task subset): resume with the same env.task_sampler")
        self.counts = counts.clone().double()
        g = state.get("guided_after_ab")
        if g is not None and g.numel() == self.num_envs:
            self._guided_after_ab = g.clone().bool()
