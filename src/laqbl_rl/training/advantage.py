"""Advantages for two actors that take turns on one env (paper Section IV.B: pi^a and pi^q act
sequentially, each consuming one env step; Section V.B.2: both trained by PPO).

**The scheme (decision-point GAE).** Each actor is trained only on the steps where it decides (its
*own* steps: the action actor on move steps, the query actor on query steps). From one of its
decisions at env step ``t_k`` to its next decision at ``t_{k+1}``, the rewards that arrive on the way
(also those on the other actor's steps: e.g. the task reward, which arrives on the query step that
completes it, is also the outcome of the move before) are credited to decision ``k``, discounted per
env step, and the next decision's value is discounted by the env steps in between::

    R_k     = sum_{j = t_k}^{t_{k+1} - 1} gamma^(j - t_k) r_j
    delta_k = R_k + gamma^(t_{k+1} - t_k) V(s_{t_{k+1}}) - V(s_{t_k})
    A_k     = delta_k + lambda * gamma^(t_{k+1} - t_k) * A_{k+1}
    G_k     = A_k + V(s_{t_k})                      (the critic's target)

This is GAE on the semi-Markov decision process each actor sees (lambda applies per own decision).

**Discount clock** (``discount``, config key ``loss.discount``):

* ``"per_decision"`` (the default): each actor discounts by ``gamma`` per *own decision*, on its own
  clock. The rewards between two of its decisions are summed **undiscounted** within that interval and
  the next decision's value is discounted by exactly one ``gamma``::

      R_k = sum_{j = t_k}^{t_{k+1} - 1} r_j,   delta_k = R_k + gamma V(s_{t_{k+1}}) - V(s_{t_k}),
      A_k = delta_k + lambda * gamma * A_{k+1}

  Why undiscounted within the interval: what arrives between two decisions (the task reward paid on
  the query step that follows a move) is the outcome of that one decision, and the interval is part of
  the other actor's turn, not time the deciding actor spends. Why per decision at all: LTL2Action's
  gamma = 0.94 was chosen for one decision per move; on LAQBL's alternating turns (move, query) a
  per-env-step gamma is squared per move (0.94^2 = 0.88), and at that discount the objective no longer
  prefers the paper's reactive behaviour (README, "The objective check"). Per decision, gamma keeps the
  meaning it has in LTL2Action (one discount per move for pi^a, one per query opportunity for pi^q).
* ``"per_step"``: discounted per env step, as above (the equations of the previous paragraph).

With ``own`` all True (one actor on every step) both clocks are the same: ordinary GAE.
An episode's end (``done``: terminated, or truncated at the 200-step limit, which is part of the task:
no reward can follow it) stops the sums with V = 0 after it. At the end of a collected batch, a
decision whose next own decision lies beyond the batch can be bootstrapped only if the batch's last
next-state is an own step (its value is ``next_value``); otherwise the decision is left out of the
loss (``valid`` is False): at most one decision per env row and actor, and exact instead of biased.

``own`` all True gives ordinary GAE (the *query action* baseline's single actor).
"""

from __future__ import annotations

import torch

__all__ = ["DISCOUNT_MODES", "decision_point_gae"]

DISCOUNT_MODES = ("per_decision", "per_step")


@torch.no_grad()
def decision_point_gae(reward: torch.Tensor, done: torch.Tensor, own: torch.Tensor, value: torch.Tensor,
                       next_value: torch.Tensor, next_own: torch.Tensor, gamma: float, lmbda: float,
                       discount: str = "per_decision") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Advantages and value targets of one actor over a batch ``[B, T]`` (time last).

    Args:
        reward, done, own, value: [B, T]: reward of each env step, whether the episode ended at that step,
            whether the step is one of this actor's decisions, and the critic's V(s_t).
        next_value: [B]: V(s_T), the critic on the last step's next state.
        next_own: [B] bool: s_T is one of this actor's decision states.
        gamma, lmbda: the discount (per own decision or per env step, by ``discount``) and GAE lambda
            (per own decision).
        discount: ``"per_decision"`` or ``"per_step"`` (module docstring).

    Returns:
        (advantage, value_target, valid), each [B, T]; meaningful where ``own & valid``.
    """
    if discount not in DISCOUNT_MODES:
        raise ValueError(f"discount={discount!r}: choose one of {DISCOUNT_MODES}")
    # per env step: every step multiplies by gamma; per decision: only own decisions do
    step_gamma = gamma if discount == "per_step" else 1.0
    b, t_len = reward.shape
    reward, value = reward.float(), value.float()
    done, own = done.bool(), own.bool()
    dev = reward.device
    zeros = torch.zeros(b, device=dev)
    nv = torch.where(next_own, next_value.float(), zeros)  # value of the next own decision
    na = zeros.clone()  # advantage at the next own decision
    pr = zeros.clone()  # discounted reward from the current position to the next own decision (excl.)
    ones = torch.ones(b, device=dev)
    pd = ones.clone()  # discount from the current position to the next own decision
    valid_next = next_own.clone()
    adv = torch.zeros(b, t_len, device=dev)
    valid = torch.zeros(b, t_len, dtype=torch.bool, device=dev)
    own_gamma, step_gammas = torch.full((b,), gamma, device=dev), torch.full((b,), step_gamma, device=dev)
    for t in range(t_len - 1, -1, -1):
        d = done[:, t]
        # the episode ended at t: nothing after t counts (and the decision is complete)
        nv = torch.where(d, zeros, nv)
        na = torch.where(d, zeros, na)
        pr = torch.where(d, zeros, pr)
        pd = torch.where(d, ones, pd)
        valid_next = valid_next | d
        o = own[:, t]
        pr = reward[:, t] + step_gamma * pr
        pd = torch.where(o, own_gamma, step_gammas) * pd
        a = pr + pd * nv - value[:, t] + lmbda * pd * na
        adv[:, t] = torch.where(o, a, zeros)
        valid[:, t] = o & valid_next
        # an own decision becomes "the next one" for the steps before it
        nv = torch.where(o, value[:, t], nv)
        na = torch.where(o, a, na)
        pr = torch.where(o, zeros, pr)
        pd = torch.where(o, ones, pd)
        valid_next = valid_next | o
    return adv, adv + value, valid
