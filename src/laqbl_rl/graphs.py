"""LTL formulas as fixed-size graph tensors for a GNN (LTL2Action's encoding).

A formula's syntax tree is the graph: one node per syntax-tree node (shared subformulas are *not*
merged, so the node count is ``formula.size``). Messages flow **child -> parent**, so after a few
rounds the root summarises the formula; every node also has a self loop. Edge types:

* :data:`EDGE_SELF` = 0: the self loop,
* :data:`EDGE_ARG` = 1: operand of a unary operator (``!``, ``X``, ``F``, ``G``),
* :data:`EDGE_ARG1` = 2: left operand of a binary operator (``&``, ``|``, ``U``),
* :data:`EDGE_ARG2` = 3: right operand of a binary operator.

A node's feature is a token id of a :class:`FormulaVocabulary`. The padded format (what the belief
transform stores under ``keys.BELIEF_TOKENS`` / ``BELIEF_PARENTS`` / ``BELIEF_EDGE_TYPES``) is three
1-D tensors of length ``max_nodes`` (default 64) per formula, nodes in pre-order, **root = node 0**:

* ``tokens`` int16: token id of the node, ``0`` (PAD) after the last node,
* ``parents`` int16: index of the parent node, ``-1`` for the root and for padding,
* ``edge_types`` int8: type of the edge from the node to its parent, ``0`` for the root and padding.

:func:`to_pyg_batch` turns ``[G, N]`` stacks of these into torch_geometric's flat format.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

from .ltl import formula as _f
from .ltl.formula import FALSE, OPERATORS, TRUE, Formula, prop

__all__ = [
    "EDGE_ARG", "EDGE_ARG1", "EDGE_ARG2", "EDGE_SELF", "NUM_EDGE_TYPES", "OPERATOR_TOKENS", "PAD",
    "FormulaGraphEncoder", "FormulaVocabulary", "PyGBatch", "decode", "to_pyg_batch",
]  # fmt: skip

EDGE_SELF, EDGE_ARG, EDGE_ARG1, EDGE_ARG2 = 0, 1, 2, 3
NUM_EDGE_TYPES = 4

PAD = 0  #: token id of padding
#: the fixed token ids of the operators and constants; propositions follow from ``len + 1`` on.
OPERATOR_TOKENS = {
    op: i + 1
    for i, op in enumerate(("true", "false", "not", "and", "or", "next", "eventually", "always", "until"))
}
_BUILD = {"not": _f.neg, "and": _f.conj, "or": _f.disj, "next": _f.next_, "eventually": _f.eventually,
          "always": _f.always, "until": _f.until, "true": lambda: TRUE, "false": lambda: FALSE}  # fmt: skip
_INT16_MAX = 32767


class FormulaVocabulary:
    """Token ids of formula nodes for one environment's propositions.

    Ids: ``0`` = PAD; ``1..9`` = ``true, false, not, and, or, next, eventually, always, until`` (see
    :data:`OPERATOR_TOKENS`); ``10 + i`` = ``propositions[i]`` (so the order of ``propositions`` matters).

    Attributes:
        propositions: the proposition names, as given.
        size: number of token ids including PAD (``10 + len(propositions)``), the embedding table size.
    """

    def __init__(self, propositions: Sequence[str]):
        if isinstance(propositions, str):
            raise TypeError(f"propositions must be a sequence of names, not the string {propositions!r}")
        self.propositions: tuple[str, ...] = tuple(propositions)
        for name in self.propositions:
            prop(name)  # raises ValueError for a name formulas cannot use
        if len(set(self.propositions)) != len(self.propositions):
            raise ValueError(f"duplicate proposition names in {self.propositions}")
        first = len(OPERATOR_TOKENS) + 1
        self._prop_tokens = {name: first + i for i, name in enumerate(self.propositions)}
        self.size: int = first + len(self.propositions)
        if self.size > _INT16_MAX + 1:
            raise ValueError(f"{len(self.propositions)} propositions do not fit int16 token ids")
        self._symbols = ("<pad>", *OPERATOR_TOKENS, *self.propositions)

    def token(self, node: Formula) -> int:
        """Token id of one syntax-tree node (its operator, or its name for a proposition)."""
        if node.op == "prop":
            try:
                return self._prop_tokens[node.name]
            except KeyError:
                raise self._unknown({node.name}) from None
        return OPERATOR_TOKENS[node.op]

    def symbol(self, token: int) -> str:
        """Inverse of :meth:`token`: the operator name (``'and'``, ...), proposition name or ``'<pad>'``."""
        if not 0 <= token < self.size:
            raise ValueError(f"token id {token} is outside this vocabulary (size {self.size})")
        return self._symbols[token]

    def check(self, formula: Formula) -> None:
        """Raise ``ValueError`` if ``formula`` uses a proposition that is not in the vocabulary."""
        unknown = formula.props.difference(self._prop_tokens)
        if unknown:
            raise self._unknown(unknown)

    def _unknown(self, names) -> ValueError:
        return ValueError(
            f"proposition(s) {sorted(names)} not in the vocabulary {self.propositions}: build the "
            "vocabulary from all of the environment's proposition names"
        )

    def __repr__(self) -> str:
        return f"FormulaVocabulary({self.propositions!r})"


class FormulaGraphEncoder:
    """Encodes formulas as padded ``(tokens, parents, edge_types)`` tensors (format: module docstring).

    Args:
        propositions: the environment's proposition names, or a :class:`FormulaVocabulary`.
        max_nodes: ``N``, the padded length; a formula with more nodes cannot be encoded.
        cache_size: encodings kept (keyed by the hash-consed formula); the cache is cleared when full.
    """

    def __init__(self, propositions, max_nodes: int = 64, cache_size: int = 65536):
        self.vocabulary = (
            propositions if isinstance(propositions, FormulaVocabulary) else FormulaVocabulary(propositions)
        )
        if not 1 <= max_nodes <= _INT16_MAX + 1:
            raise ValueError(f"max_nodes must be in [1, {_INT16_MAX + 1}] (int16 parents), got {max_nodes}")
        self.max_nodes = int(max_nodes)
        self.cache_size = int(cache_size)
        self._cache: dict[Formula, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def encode(self, formula: Formula) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(tokens int16 [N], parents int16 [N], edge_types int8 [N])``, nodes in pre-order, root = 0.

        The result is cached and shared between calls: treat it as read-only (``clone()`` to modify).
        Raises ``ValueError`` for a formula with more than ``max_nodes`` nodes or an unknown proposition.
        """
        hit = self._cache.get(formula)
        if hit is not None:
            return hit
        if not isinstance(formula, Formula):
            raise TypeError(f"expected a Formula, got {type(formula).__name__}: {formula!r}")
        if formula.size > self.max_nodes:
            raise ValueError(
                f"formula has {formula.size} nodes, more than the encoder's limit of {self.max_nodes}: "
                f"raise it with FormulaGraphEncoder(..., max_nodes={formula.size}) or more: {formula}"
            )
        self.vocabulary.check(formula)
        n = self.max_nodes
        tokens, parents, types = [PAD] * n, [-1] * n, [EDGE_SELF] * n
        stack = [(formula, -1, EDGE_SELF)]
        i = 0
        while stack:  # pre-order, same order as Formula.subformulas()
            f, parent, etype = stack.pop()
            tokens[i], parents[i], types[i] = self.vocabulary.token(f), parent, etype
            if len(f.args) == 1:
                stack.append((f.args[0], i, EDGE_ARG))
            elif len(f.args) == 2:
                stack.append((f.args[1], i, EDGE_ARG2))
                stack.append((f.args[0], i, EDGE_ARG1))
            i += 1
        out = (
            torch.tensor(tokens, dtype=torch.int16),
            torch.tensor(parents, dtype=torch.int16),
            torch.tensor(types, dtype=torch.int8),
        )
        if len(self._cache) >= self.cache_size:
            self._cache.clear()
        self._cache[formula] = out
        return out

    def encode_into(self, formula: Formula, tokens_out, parents_out, edge_types_out) -> None:
        """Write :meth:`encode`'s three rows into preallocated length-``N`` tensors (e.g. views of a
        ``[B, K, N]`` belief buffer), converting dtype/device as ``Tensor.copy_`` does."""
        tokens, parents, types = self.encode(formula)
        tokens_out.copy_(tokens)
        parents_out.copy_(parents)
        edge_types_out.copy_(types)

    def encode_batch(self, formulas: Sequence[Formula]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Stacked encodings: ``(tokens int16 [G, N], parents int16 [G, N], edge_types int8 [G, N])``."""
        rows = [self.encode(f) for f in formulas]
        if not rows:
            return tuple(
                torch.zeros(0, self.max_nodes, dtype=d) for d in (torch.int16, torch.int16, torch.int8)
            )
        return tuple(torch.stack(col) for col in zip(*rows))  # type: ignore[return-value]

    def __getstate__(self):  # don't ship the cache to collector workers / checkpoints
        return {**self.__dict__, "_cache": {}}

    def __repr__(self) -> str:
        return f"FormulaGraphEncoder({self.vocabulary.propositions!r}, max_nodes={self.max_nodes})"


class PyGBatch(NamedTuple):
    """A batch of formula graphs in torch_geometric's flat format (all int64, on the input's device).

    Attributes:
        node_tokens: ``[M]`` token id of each real node, graphs concatenated in order, each in pre-order.
        edge_index: ``[2, E]`` source -> target (``edge_index[0]`` is the child, ``[1]`` the parent):
            first the ``M`` self loops (node ``m`` -> ``m``), then the child -> parent edges ordered by child.
        edge_type: ``[E]`` :data:`EDGE_SELF` / :data:`EDGE_ARG` / :data:`EDGE_ARG1` / :data:`EDGE_ARG2`.
        root_index: ``[G]`` position of each graph's root in ``node_tokens``.
        batch: ``[M]`` graph id of each node.
    """

    node_tokens: torch.Tensor
    edge_index: torch.Tensor
    edge_type: torch.Tensor
    root_index: torch.Tensor
    batch: torch.Tensor


def to_pyg_batch(tokens: torch.Tensor, parents: torch.Tensor, edge_types: torch.Tensor) -> PyGBatch:
    """Flatten ``[G, N]`` padded graphs (any integer dtypes, one device) into a :class:`PyGBatch`.

    Vectorised (no loop over graphs). A node is real where its token is not PAD; every graph must
    have a root (``tokens[:, 0] != 0``): select the filled belief slots (``BELIEF_MASK``) first.
    """
    if tokens.dim() != 2 or tokens.shape[1] == 0 or not tokens.shape == parents.shape == edge_types.shape:
        raise ValueError(
            f"expected three [G, N >= 1] tensors of one shape, got {tuple(tokens.shape)}, "
            f"{tuple(parents.shape)}, {tuple(edge_types.shape)}"
        )
    g, n = tokens.shape
    real = (tokens != PAD).reshape(-1)
    if not bool(real.view(g, n)[:, 0].all()):
        empty = (~real.view(g, n)[:, 0]).nonzero().flatten().tolist()
        raise ValueError(f"graphs {empty} have no root node (all padding): drop empty slots first")
    new_id = torch.cumsum(real, 0) - 1  # position in the concatenated node list, for real slots
    graph_of = torch.arange(g, device=tokens.device).repeat_interleave(n)
    node_tokens = tokens.reshape(-1)[real].long()
    batch = graph_of[real]
    m = node_tokens.numel()
    flat_parents = parents.reshape(-1).long()
    child = (real & (flat_parents >= 0)).nonzero().flatten()  # slots of non-root real nodes
    src = new_id[child]
    dst = new_id[graph_of[child] * n + flat_parents[child]]
    loops = torch.arange(m, device=tokens.device)
    edge_index = torch.cat([torch.stack([loops, loops]), torch.stack([src, dst])], dim=1)
    self_types = torch.full((m,), EDGE_SELF, dtype=torch.long, device=tokens.device)
    edge_type = torch.cat([self_types, edge_types.reshape(-1)[child].long()])
    root_index = new_id.view(g, n)[:, 0].clone()
    return PyGBatch(node_tokens, edge_index, edge_type, root_index, batch)


def decode(
    tokens: torch.Tensor, parents: torch.Tensor, edge_types: torch.Tensor, vocabulary: FormulaVocabulary
) -> Formula:
    """Rebuild the formula of one padded graph (inverse of :meth:`FormulaGraphEncoder.encode`).

    Raises ``ValueError`` if the tensors are not a well-formed encoding (wrong arity, edge types or order).
    """
    toks, pars, types = (t.reshape(-1).tolist() for t in (tokens, parents, edge_types))
    n = next((i for i, t in enumerate(toks) if t == PAD), len(toks))
    if n == 0:
        raise ValueError("empty graph: node 0 (the root) is padding")
    if any(t != PAD for t in toks[n:]):
        raise ValueError(f"real nodes after padding at index {n}")
    children: list[list[tuple[int, int]]] = [[] for _ in range(n)]  # (edge type, child) per node
    for i in range(1, n):
        if not 0 <= pars[i] < i:
            raise ValueError(f"node {i} has parent {pars[i]}: parents must come earlier (pre-order)")
        children[pars[i]].append((types[i], i))
    if pars[0] != -1:
        raise ValueError(f"the root (node 0) has parent {pars[0]}, expected -1")
    built: list[Formula | None] = [None] * n
    first_prop = len(OPERATOR_TOKENS) + 1
    for i in reversed(range(n)):  # children before parents
        sym = vocabulary.symbol(toks[i])  # also checks the id is in range
        op = sym if toks[i] < first_prop else "prop"  # ids, not names: a proposition may be called "and"
        got = sorted(t for t, _ in children[i])
        want = [[], [EDGE_ARG], [EDGE_ARG1, EDGE_ARG2]][OPERATORS[op]]
        if got != want:
            raise ValueError(f"node {i} ({sym}) has child edge types {got}, expected {want}")
        args = [built[c] for _, c in sorted(children[i])]
        built[i] = prop(sym) if op == "prop" else _BUILD[op](*args)
    return built[0]  # type: ignore[return-value]
