"""Feature extractors: the formula-graph R-GCN and the state CNNs (LTL2Action's architectures).

* :class:`RGCNRootEncoder` computes ``x_psi``, the root-node feature of a formula graph, of the
  paper's Eq. (4) (Sec. V.B: "the feature x_psi of the top node of each LTL graph is treated as the
  feature of the graph"). It is LTL2Action's "R-GCN 8x32 root, shared" encoder without its final
  ``Linear(32, 32)``, which is the readout ``f`` of :class:`~laqbl_rl.models.BeliefLTLEmbedding`.
* :class:`GridCNN` is LTL2Action's image encoder for the 7x7x13 letter grid (Sec. VI.A/VI.B.2:
  "a 3-layer CNN and ReLU activations"); :class:`ImageCNN` a small Nature-DQN-like encoder for the
  80x60 RGB camera of the piping-inspection task (Sec. VI.C).

Every module here has an ``out_features`` attribute (the width of its output).
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import RGCNConv

from ..graphs import EDGE_SELF, NUM_EDGE_TYPES, PyGBatch

__all__ = ["GridCNN", "ImageCNN", "RGCNRootEncoder"]


class RGCNRootEncoder(nn.Module):
    """LTL2Action's shared-weight R-GCN (Schlichtkrull et al. 2018) over formula syntax trees.

    ``h0 = Embedding(token)`` (equal to LTL2Action's ``Linear(one-hot -> hidden)``: a row of the
    table is a weight column plus the bias); then ONE :class:`torch_geometric.nn.RGCNConv`
    ``(2*hidden -> hidden, 4 relations)`` is applied ``layers`` times to ``cat([h, h0])``, each time
    followed by ``tanh``. The output is the root node's ``h`` of each graph.

    The conv matches DGL's ``RelGraphConv(self_loop=True, bias=True)`` used by LTL2Action: a
    per-relation weight on every edge (the graph's explicit self loops are relation ``EDGE_SELF``),
    plus a root weight and a bias. It sums messages (``aggr="add"`` as DGL); in a syntax tree a node
    receives at most one message per relation, so PyG's default ``"mean"`` would give the same.

    **Implementation** (``impl``): ``"fused"`` (default) computes exactly what the ``RGCNConv`` computes,
    from the same parameters (``conv.weight`` [R, in, out], ``conv.root``, ``conv.bias``): per round one
    matmul for the self loop and root weight together, and per relation one matmul on the children of
    that relation only and one ``index_add`` into their parents; the ``h0`` halves are computed once for
    all rounds (:meth:`_fused`). ``"pyg"`` calls the ``RGCNConv``. Why not always the latter: on
    this project's small trees ``RGCNConv`` runs one ``propagate`` per relation and round (32 per
    forward), and that Python overhead made it about 2x slower on a PPO minibatch (13 ms vs 6.9 ms
    forward+backward for 30 graphs, benchmarks/bench_models.py); tests check the two agree.

    Args:
        vocab_size: number of token ids (``FormulaVocabulary.size``, PAD included).
        hidden: feature width (32 in LTL2Action).
        layers: rounds of message passing with the shared conv (8 in LTL2Action).
        impl: ``"fused"`` or ``"pyg"``.
    """

    def __init__(self, vocab_size: int, hidden: int = 32, layers: int = 8, impl: str = "fused"):
        super().__init__()
        if impl not in ("fused", "pyg"):
            raise ValueError(f"impl must be 'fused' or 'pyg', got {impl!r}")
        self.impl = impl
        self.layers = int(layers)
        self.out_features = int(hidden)
        self.embed = nn.Embedding(vocab_size, hidden)
        self.conv = RGCNConv(2 * hidden, hidden, num_relations=NUM_EDGE_TYPES, aggr="add")

    def forward(self, graphs: PyGBatch) -> torch.Tensor:
        """``graphs``: the output of :func:`laqbl_rl.graphs.to_pyg_batch` for ``G`` graphs.

        Returns the root features ``x_psi``, float ``[G, hidden]``.
        """
        h0 = self.embed(graphs.node_tokens)
        h = h0
        if self.impl == "pyg":
            for _ in range(self.layers):
                h = torch.tanh(self.conv(torch.cat([h, h0], dim=-1), graphs.edge_index, graphs.edge_type))
            return h[graphs.root_index]
        return self._fused(graphs, h0)

    def _fused(self, graphs: PyGBatch, h0: torch.Tensor) -> torch.Tensor:
        """What ``RGCNConv`` computes on a syntax tree, in fewer operations (class docstring).

        Every node has exactly one self loop (relation ``EDGE_SELF``) and, unless it is a root, one edge
        to its parent (relation 1..3), so one round is::

            h' = tanh( h W_self + h W_root + b + sum_{c child of v, type t} h_c W_t )   (input [h, h0])

        The self-loop and root weights are folded into one matrix, the h0 halves of all products are
        computed once for all rounds, and the child messages are computed per relation on the children
        of that relation only (not for every node and every relation).
        """
        hid = self.out_features
        w, root_w, bias = self.conv.weight, self.conv.root, self.conv.bias  # [R, 2h, h], [2h, h], [h]
        own_w = w[EDGE_SELF] + root_w  # the self loop and the root weight act on the same input
        h = h0
        const = torch.addmm(bias, h0, own_w[hid:])  # [M, h]: the h0 half + bias, fixed over rounds
        src, dst = graphs.edge_index
        m = h0.shape[0]
        child_edges = slice(m, None)  # the first M edges are the self loops (to_pyg_batch's order)
        c_src, c_dst, c_type = src[child_edges], dst[child_edges], graphs.edge_type[child_edges]
        groups = []
        for r in range(NUM_EDGE_TYPES):
            if r == EDGE_SELF:
                continue
            sel = (c_type == r).nonzero().squeeze(-1)
            if sel.numel():
                s_r, d_r = c_src.index_select(0, sel), c_dst.index_select(0, sel)
                groups.append((s_r, d_r, w[r, :hid], h0.index_select(0, s_r) @ w[r, hid:]))
        for _ in range(self.layers):
            out = torch.addmm(const, h, own_w[:hid])
            for s_r, d_r, w_r, c_r in groups:
                out = out.index_add(0, d_r, torch.addmm(c_r, h.index_select(0, s_r), w_r))
            h = torch.tanh(out)
        return h.index_select(0, graphs.root_index)


def _flatten_images(x: torch.Tensor, shape: tuple[int, int, int]) -> tuple[torch.Tensor, torch.Size]:
    if x.dim() < 3 or tuple(x.shape[-3:]) != shape:
        raise ValueError(f"expected images [..., {shape[0]}, {shape[1]}, {shape[2]}], got {tuple(x.shape)}")
    lead = x.shape[:-3]
    return x.reshape(-1, *shape), lead


class GridCNN(nn.Module):
    """LTL2Action's grid encoder: three 2x2 convs 13 -> 16 -> 32 -> 64, ReLU after each, flattened.

    Input float ``[*, 13, 7, 7]`` (channels first, as ``keys.OBSERVATION`` of the grid env); output
    ``[*, 1024]`` (64 channels x 4 x 4). Any number of leading dims.
    """

    def __init__(self, in_channels: int = 13, height: int = 7, width: int = 7):
        super().__init__()
        self.in_shape = (in_channels, height, width)
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, 16, 2), nn.ReLU(),
            nn.Conv2d(16, 32, 2), nn.ReLU(),
            nn.Conv2d(32, 64, 2), nn.ReLU(),
            nn.Flatten(),
        )  # fmt: skip
        self.out_features = 64 * (height - 3) * (width - 3)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x, lead = _flatten_images(obs, self.in_shape)
        return self.net(x.float()).reshape(*lead, self.out_features)


class ImageCNN(nn.Module):
    """Nature-DQN-like camera encoder (Mnih et al. 2015): convs 32@8x8/4, 64@4x4/2, 64@3x3/1 with
    ReLU, flattened (no final Linear: the actor/critic MLPs follow, as for :class:`GridCNN`).

    Input ``[*, C, H, W]`` channels first; ``uint8`` images are scaled to ``[0, 1]``, float images are
    taken as already scaled. For the 80x60 RGB pipe camera the output is ``[*, 1536]`` (64 x 4 x 6);
    ``out_features`` is computed from ``(in_channels, height, width)`` at construction.
    """

    def __init__(self, in_channels: int = 3, height: int = 60, width: int = 80):
        super().__init__()
        self.in_shape = (in_channels, height, width)
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, 32, 8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
            nn.Flatten(),
        )  # fmt: skip
        with torch.no_grad():
            self.out_features = int(self.net(torch.zeros(1, *self.in_shape)).shape[-1])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x, lead = _flatten_images(obs, self.in_shape)
        x = x.float() / 255.0 if x.dtype == torch.uint8 else x.float()
        return self.net(x).reshape(*lead, self.out_features)
