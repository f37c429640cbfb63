"""Imitation of the guides' moves where they beat the agent's own (beyond the paper, a training aid for issue #8;
``loss.guide_imitation_coeff``).

Why: the guides (:mod:`~laqbl_rl.training.guided`) walk the scripted reactive policy's moves after a reading, and
PPO leaves those moves out of the action actor's loss: they are not its own samples. So at the states where the
agent's own choice has become a fixed habit (on 16 tasks: the tasks whose way round is long always go through
after a Beginner reading, docs/reactivity_log.md, "Sixteen tasks over seeds"), the only samples of the other
choice are the guide's, and PPO never learns from them: a move the policy gives probability ~0 is never drawn,
and an importance ratio to it would be clipped at once.

This term learns from them where they turned out better than the agent's own policy does, as self-imitation
learning does with the agent's own good past moves (Oh et al. 2018, "Self-Imitation Learning"; here the moves
are the demonstrator's, as in advantage-weighted behaviour cloning). For a minibatch's guided moves ``G``::

    L_imit = c * (1 / |G|) * sum_{t in G} -log pi(a_t | s_t) * max(A_t, 0) / sigma

* ``A_t``: decision-point GAE (:func:`~laqbl_rl.training.advantage.decision_point_gae`, the run's gamma, lambda
  and discount clock) with the guided moves counted as the action actor's decisions, so ``A_t`` is what the
  guided move and what followed it earned above the critic's ``V(s_t)`` (the value of the agent's own policy at
  that state). Only a positive ``A_t`` is imitated: where the agent's own policy already does as well as the
  script, or better, the term is 0.
* ``sigma``: the standard deviation of the PPO advantages of the batch's own move decisions when
  ``loss.normalize_advantage`` is on (the scale the PPO term sees), else 1; so ``c`` weighs the term against
  the clipped surrogate in the same units.
* ``c``: ``loss.guide_imitation_coeff`` (0, the default: off, the paper's PPO alone).

The PPO term, the critic's targets and the own decisions' advantages are unchanged by it (the guided moves
stay env transitions to them). Evaluation never guides, so its figures are the agent's own.
"""

from __future__ import annotations

import torch

__all__ = ["guide_imitation_loss"]


def guide_imitation_loss(log_prob: torch.Tensor, advantage: torch.Tensor, scale: float) -> torch.Tensor:
    """``mean(-log_prob * max(advantage, 0) / scale)`` over the guided moves (module docstring; ``log_prob``
    carries the gradient, the weights do not). ``log_prob`` and ``advantage`` have the same number of entries;
    none: 0 (a minibatch without guided moves). ``scale`` > 0."""
    if scale <= 0:
        raise ValueError(f"guide_imitation_loss needs scale > 0 (the PPO advantages' std, or 1), got {scale}")
    log_prob, advantage = log_prob.reshape(-1), advantage.reshape(-1)
    if log_prob.shape != advantage.shape:
        raise ValueError(f"guide_imitation_loss: {log_prob.numel()} log-probs for {advantage.numel()} advantages")
    if log_prob.numel() == 0:
        return log_prob.sum()
    weight = advantage.detach().clamp(min=0.0) / scale
    return -(log_prob * weight).mean()
