"""The belief-embedding experiment (paper Section V.A, Fig. 4): the action policy's features over rollouts,
their PCA and the canonical correlation with the uncertainty observed at the ab cell.

:func:`collect_features` rolls a run's policy out and keeps, at every move step (where pi^a acts), the
features pi^a's heads read: its trunk's ``concat(CNN(s), e_b)`` (the paper's "concatenated state vector and
embedding of belief LTL"). The uncertainty is the paper's: the probability the detector reports at the ab
cell ("the agent observes this probability as its uncertainty in the grid ab"), i.e. the episode's
confidence p (0.60..1.00 with the ``accuracy`` detector), read off the evidence of the first query at an
ab cell. Before that query the belief holds only the task, so the features cannot carry p: those rows are
flagged (``observed`` False) and left out of the CCA.

=================  =================  =====================================================================
:func:`collect_features` output       (numpy; n = move steps collected)
=================  =================  =====================================================================
``features``       float32 [n, D]     pi^a's trunk output, ``D = state_dim + e_b dim`` (grid: 64 + 32)
``state_dim``      int                how many leading columns are CNN(s); the rest is e_b
``task``           int64 [n]          index of the episode's task in the sampler's ``tasks``
``confidence``     float32 [n]        the episode's detector confidence p (the same at every query)
``observed``       bool [n]           an ab-cell query has reported p earlier in this episode
``reported_a``     float32 [n]        O(a) of that first ab-cell query (p or 1 - p; NaN before it)
``entropy``        float32 [n]        entropy (nats) of the belief the policy sees
=================  =================  =====================================================================

:func:`cca_correlation` and :func:`pca_cca` need scikit-learn (the ``figures`` extra).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict.nn import InteractionType, set_interaction_type

from . import keys
from .methods import MOVE_PHASE
from .models import features_key
from .transforms import BeliefProgression, EventDetector

__all__ = ["cca_correlation", "collect_features", "pca_cca"]


def _transform(env, cls):
    found = [t for t in env.transform if isinstance(t, cls)]
    if not found:
        raise ValueError(f"the env stack has no {cls.__name__}: build it with make_grid_env / make_env_for")
    return found[0]


@torch.no_grad()
def collect_features(env, models, steps: int) -> dict:
    """Roll ``models.policy`` (sampling, as in evaluation) on the batched ``env`` for ``steps`` env steps
    (every env, with resets) and collect the rows of the module docstring's table."""
    belief_t, detector_t = _transform(env, BeliefProgression), _transform(env, EventDetector)
    tasks = getattr(belief_t.task_sampler, "tasks", None)
    if tasks is None:
        raise ValueError("collect_features needs a sampler of fixed tasks (task_sampler fig4, section_va, fig5)")
    task_index = {t.formula: i for i, t in enumerate(tasks)}
    group_cols = detector_t.groups[0]  # the ab cell's columns (a, b)
    trunk = models.policies[keys.ACTION].module[0]
    feats = features_key(keys.ACTION)
    b = env.batch_size[0]
    seen = torch.full((b, 2), float("nan"))  # O(a), O(b) of the first ab-cell query this episode (NaN: not yet)
    out = {k: [] for k in ("features", "task", "confidence", "observed", "reported_a", "entropy")}
    td = env.reset()
    with set_interaction_type(InteractionType.RANDOM):
        for _ in range(steps):
            td = models.policy(td)
            phase = td.get(keys.PHASE, None)
            rows = torch.ones(b, dtype=torch.bool) if phase is None else phase == MOVE_PHASE
            if rows.any():
                sub = trunk(td[rows].select(*trunk.in_keys))
                w = td.get(keys.BELIEF_WEIGHTS)[rows]
                out["features"].append(sub.get(feats))
                out["task"].append(torch.tensor([task_index[belief_t.episodes[i].task.formula]
                                                 for i in rows.nonzero().squeeze(-1).tolist()]))
                out["confidence"].append(detector_t.confidence[rows].clone())
                out["observed"].append(~seen[rows, 0].isnan())
                out["reported_a"].append(seen[rows, 0].clone())
                out["entropy"].append(-(w * w.clamp_min(1e-12).log()).sum(-1))
            step, td = env.step_and_maybe_reset(td)
            nxt = step.get("next")
            hit = nxt.get(keys.QUERIED) & nxt.get(keys.UNCERTAIN_CELL)
            first = (hit & seen[:, 0].isnan()).unsqueeze(-1)
            seen = torch.where(first, nxt.get(keys.EVIDENCE)[:, group_cols], seen)
            seen[nxt.get(keys.DONE).reshape(b)] = float("nan")  # a new episode starts
    res = {k: torch.cat(v).numpy() for k, v in out.items()}
    res["state_dim"] = int(trunk.module.state_encoder.out_features)
    return res


def cca_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """The first canonical correlation between ``x`` [n, p] and ``y`` [n] or [n, q] (scikit-learn's
    ``CCA(n_components=1)``): the correlation of the two first canonical variates, in [0, 1]."""
    from sklearn.cross_decomposition import CCA

    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    y = np.asarray(y, dtype=np.float64).reshape(len(y), -1)
    if len(x) != len(y) or len(x) < 3:
        raise ValueError(f"CCA needs the same number (>= 3) of rows in x and y, got {len(x)} and {len(y)}")
    if np.any(y.std(0) == 0) or np.all(x.std(0) == 0):
        raise ValueError("CCA is undefined when y (or every column of x) is constant: collect rows with varied "
                         "uncertainty (more episodes, the accuracy detector)")
    u, v = CCA(n_components=1, max_iter=2000).fit(x, y).transform(x, y)
    return float(abs(np.corrcoef(u[:, 0], v.reshape(len(v), -1)[:, 0])[0, 1]))


def pca_cca(features: np.ndarray, uncertainty: np.ndarray, rows: np.ndarray, n_components: int = 3) -> dict:
    """PCA of ``features`` [n, D] (all rows), then :func:`cca_correlation` between the PCA features of the
    rows ``rows`` (bool [n]) and their ``uncertainty``. Returns ``{"pcs": [n, n_components], "explained":
    [n_components], "cca": float, "n": rows used}``."""
    from sklearn.decomposition import PCA

    pca = PCA(n_components=n_components, random_state=0).fit(features)
    pcs = pca.transform(features)
    return {"pcs": pcs, "explained": pca.explained_variance_ratio_.tolist(),
            "cca": cca_correlation(pcs[rows], uncertainty[rows]), "n": int(rows.sum())}
