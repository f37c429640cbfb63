"""The belief-LTL embedding ``E_belief`` (paper Sec. V.B "Graph Embedding of Belief LTL", Eq. 4).

    e_b = E_belief({(psi, b(psi)) | psi in Psi}) = f( sum_{psi in Psi} x_psi * b(psi) )

``x_psi`` is the R-GCN feature of the root node of formula ``psi``'s syntax-tree graph
(:class:`~laqbl_rl.models.encoders.RGCNRootEncoder`), the belief ``b(psi)`` is the weight ``W_psi``
of the edge joining that root to the belief node, and ``f`` is a 1-layer fully-connected readout.

Efficiency: formulas repeat heavily across environments, belief slots and time steps (a PPO
minibatch of 256 samples x K=8 slots typically holds a few dozen distinct formulas), so the R-GCN
runs once per *unique* graph of the batch; the weighted sum is then a scatter (``index_add``) of
the unique features onto the samples.
"""

from __future__ import annotations

import functools

import torch
from torch import nn

from ..graphs import to_pyg_batch
from .encoders import RGCNRootEncoder

__all__ = ["BeliefLTLEmbedding", "unique_graphs"]


@functools.lru_cache(maxsize=64)
def _row_hash_coefficients(n: int, device: torch.device) -> torch.Tensor:
    """Fixed odd int64 multipliers, one per column (a seeded generator: the same on every call and process)."""
    g = torch.Generator().manual_seed(0x5EED)
    c = torch.randint(-(2**62), 2**62, (n,), generator=g, dtype=torch.int64) | 1
    return c.to(device)


def unique_graphs(
    tokens: torch.Tensor, parents: torch.Tensor, edge_types: torch.Tensor, by: str = "hash"
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Deduplicate ``[R, N]`` padded graphs (rows): returns ``(tokens [U, n], parents [U, n],
    edge_types [U, n], inverse [R])`` with ``row r == unique row inverse[r]``, all int64.

    The all-padding tail columns shared by every row are cut (``n <= N`` is the longest graph), and
    each node's (token, parent, edge type) is packed into one int64. ``by="hash"`` (default) then groups
    the rows by a 64-bit hash (a dot product with fixed odd multipliers, wrapping), a 1-D ``torch.unique``
    that ``benchmarks/bench_models.py`` measured 3-6x cheaper than the row sort; the grouping is checked
    exactly (every row equals its group's representative) and, should two different rows ever share a
    hash, redone by the row sort. So the result is exact either way; the order of the unique rows is the
    hashes' (deterministic, not lexicographic). ``by="sort"``: the row sort ``torch.unique(dim=0)`` alone
    (the reference; unique rows in lexicographic order).
    """
    if by not in ("hash", "sort"):
        raise ValueError(f"by={by!r}: choose 'hash' or 'sort'")
    tok, par, et = tokens.long(), parents.long(), edge_types.long()
    n = max(int((tok != 0).any(dim=0).sum()), 1)  # nodes are a prefix of each row (pre-order)
    tok, par, et = tok[:, :n], par[:, :n], et[:, :n]
    # token < 2^15 (int16), parent + 1 in [0, 2^15], edge type in [0, 255]: disjoint bit fields.
    packed = (tok << 24) | ((par + 1) << 8) | (et & 0xFF)
    uniq = None
    if by == "hash":
        row_hash = (packed * _row_hash_coefficients(n, packed.device)).sum(-1)
        _, inverse = torch.unique(row_hash, return_inverse=True)
        num_unique = int(inverse.max()) + 1 if inverse.numel() else 0
        first = torch.zeros(num_unique, dtype=torch.long, device=packed.device)
        first.scatter_(0, inverse, torch.arange(inverse.numel(), device=packed.device))  # one row per group
        uniq = packed.index_select(0, first)
        if not torch.equal(uniq.index_select(0, inverse), packed):  # a hash collision: the exact row sort
            uniq = None
    if uniq is None:
        uniq, inverse = torch.unique(packed, dim=0, return_inverse=True)
    u_tok = uniq >> 24
    u_par = ((uniq >> 8) & 0xFFFF) - 1
    u_et = uniq & 0xFF
    return u_tok, u_par, u_et, inverse


class BeliefLTLEmbedding(nn.Module):
    """``E_belief`` of Eq. (4): R-GCN root features, belief-weighted sum, linear readout ``f``.

    ``f`` is ``Linear(hidden, out)`` with **no activation** after it, exactly LTL2Action's final
    ``g_embed`` Linear. Consequences (both tested):

    * a belief with a single formula ``psi`` at weight 1 gives ``e_b = f(x_psi)``, i.e. LTL2Action's
      formula embedding, so this module also serves the LTL2Action (most-likely) baseline;
    * since ``f`` is affine, ``e_b = sum_psi b(psi) f(x_psi)`` when the weights sum to 1.

    Forward inputs are the tensordict entries of :mod:`laqbl_rl.keys`, with any leading dims ``*L``
    (``[B]`` for collection, ``[B, T]`` for a rollout): ``tokens``/``parents``/``edge_types`` integer
    ``[*L, K, N]`` (``BELIEF_TOKENS``/``BELIEF_PARENTS``/``BELIEF_EDGE_TYPES``), ``weights`` float
    ``[*L, K]`` (``BELIEF_WEIGHTS``) and ``mask`` bool ``[*L, K]`` (``BELIEF_MASK``). Slots with
    ``mask == False`` are ignored whatever they hold; a filled slot must hold a graph (root not PAD).
    A sample with no filled slot gets ``f(0)``. The weights are used as given (not renormalised).

    ``top_branch=True`` (beyond the paper) appends ``f(x_top)``, the readout of the heaviest filled slot's
    root feature (ties: the first such slot, which the belief transform fills heaviest first, ties by text),
    so the output is ``[*L, 2 * out]``: ``e_b`` and the most likely branch's own embedding, LTL2Action's
    input. Eq. 4's ``e_b`` mixes the branches by weight, so two Expert readings of one task (0.95/0.05 and
    0.05/0.95) differ by 0.9 (f(x_1) - f(x_2)) in it, while ``f(x_top)`` names the branch to follow outright.

    ``support_mean=True`` (beyond the paper) appends ``f(mean_psi x_psi)``, the readout of the *unweighted*
    mean of the filled slots' root features (after ``f(x_top)`` when both are on). An episode ends when any
    branch with positive belief is decided, however light it is, so a 0.05 branch that one query at its next
    cell would complete is as much a hazard as the 0.95 one is a goal; in Eq. 4's ``e_b`` it weighs 0.05.
    The mean shows every branch of the support at the same scale (``docs/reactivity_log.md``, "At the
    plateau, and from it", where it is measured).

    Args:
        vocab_size: ``FormulaVocabulary.size``.
        hidden: R-GCN width (32).
        out: embedding width (32).
        layers: R-GCN rounds (8).
        top_branch: also output ``f(x_top)`` (above).
        support_mean: also output ``f(mean x_psi)`` (above).
    """

    def __init__(self, vocab_size: int, hidden: int = 32, out: int = 32, layers: int = 8, top_branch: bool = False,
                 support_mean: bool = False):
        super().__init__()
        self.gnn = RGCNRootEncoder(vocab_size, hidden=hidden, layers=layers)
        self.readout = nn.Linear(hidden, out)
        self.top_branch = bool(top_branch)
        self.support_mean = bool(support_mean)
        self.out_features = int(out) * (1 + self.top_branch + self.support_mean)

    def root_features(
        self, tokens: torch.Tensor, parents: torch.Tensor, edge_types: torch.Tensor
    ) -> torch.Tensor:
        """``x_psi`` for ``[G, N]`` graphs, one R-GCN pass over all of them (no deduplication)."""
        return self.gnn(to_pyg_batch(tokens, parents, edge_types))

    def forward(
        self,
        tokens: torch.Tensor,
        parents: torch.Tensor,
        edge_types: torch.Tensor,
        weights: torch.Tensor,
        mask: torch.Tensor,
    ) -> torch.Tensor:
        """Returns ``e_b``, float ``[*L, out]``; with ``top_branch`` and/or ``support_mean``, ``[*L, out * (1 +
        top_branch + support_mean)]``: ``e_b``, then ``f(x_top)``, then ``f(mean x_psi)``."""
        return self._embed(tokens, parents, edge_types, weights, mask, None)[0]

    def forward_with_truth(self, tokens, parents, edge_types, weights, mask, truth_slot
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(forward(...), f(x_truth))``: also the readout of the root feature of the slot that ``truth_slot``
        (bool ``[*L, K]``, ``keys.TRUTH_SLOT``) marks, ``[*L, out]`` (``f(0)`` where it marks none), from the
        same R-GCN pass. For a privileged critic (``model.privileged_critic``): no actor may read it."""
        if truth_slot.shape != weights.shape:
            raise ValueError(f"truth_slot {tuple(truth_slot.shape)} must be [*L, K] like weights "
                             f"{tuple(weights.shape)}")
        return self._embed(tokens, parents, edge_types, weights, mask, truth_slot)

    def _embed(self, tokens, parents, edge_types, weights, mask, truth_slot):
        if weights.dim() < 1 or mask.shape != weights.shape:
            raise ValueError(f"weights {tuple(weights.shape)} and mask {tuple(mask.shape)} must be [*L, K]")
        if tokens.dim() != weights.dim() + 1 or tokens.shape[:-1] != weights.shape:
            raise ValueError(f"graph tensors {tuple(tokens.shape)} must be [*L, K, N] for weights "
                             f"{tuple(weights.shape)}")  # fmt: skip
        if not tokens.shape == parents.shape == edge_types.shape:
            raise ValueError("tokens, parents and edge_types must have one shape")
        lead, k, n = weights.shape[:-1], weights.shape[-1], tokens.shape[-1]
        num_samples = lead.numel()
        slots = mask.reshape(-1).nonzero().squeeze(-1)  # flat (sample, slot) ids of the filled slots
        pooled = torch.zeros(num_samples, self.gnn.out_features, device=weights.device,
                             dtype=self.readout.weight.dtype)  # fmt: skip
        top = mean = truth = pooled  # x_top, the unweighted mean, x_truth per sample (0 where none)
        if slots.numel() > 0:
            u_tok, u_par, u_et, inverse = unique_graphs(
                tokens.reshape(-1, n)[slots], parents.reshape(-1, n)[slots], edge_types.reshape(-1, n)[slots]
            )
            x = self.root_features(u_tok, u_par, u_et)  # [U, hidden]: one pass per unique graph
            w = weights.reshape(-1)[slots].to(x.dtype).unsqueeze(-1)
            owner = torch.div(slots, k, rounding_mode="floor")  # the sample of each filled slot
            x_slot = x.index_select(0, inverse)  # [filled slots, hidden]
            pooled = pooled.index_add(0, owner, x_slot * w)
            if self.top_branch:
                flat_mask = mask.reshape(num_samples, k)
                heaviest = weights.reshape(num_samples, k).masked_fill(~flat_mask, float("-inf")).argmax(-1)
                has = flat_mask.any(-1).nonzero().squeeze(-1)
                # the heaviest slot's flat id, found among the filled slots (nonzero() lists them in order)
                at = torch.searchsorted(slots, has * k + heaviest.index_select(0, has))
                top = top.index_add(0, has, x.index_select(0, inverse.index_select(0, at)))
            if self.support_mean:
                count = mask.reshape(num_samples, k).sum(-1, keepdim=True).to(x.dtype).clamp(min=1.0)
                mean = mean.index_add(0, owner, x_slot) / count
            if truth_slot is not None:
                marked = truth_slot.reshape(-1)[slots].to(x.dtype).unsqueeze(-1)
                truth = truth.index_add(0, owner, x_slot * marked)
        parts = [self.readout(pooled)]
        if self.top_branch:
            parts.append(self.readout(top))
        if self.support_mean:
            parts.append(self.readout(mean))
        e_b = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        e_truth = None if truth_slot is None else self.readout(truth).reshape(*lead, self.readout.out_features)
        return e_b.reshape(*lead, self.out_features), e_truth
