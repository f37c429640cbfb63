"""Formula -> graph tensors (laqbl_rl.graphs): the padded format, its inverse and the PyG batch."""

import subprocess
import sys

import pytest
import torch

from laqbl_rl.graphs import (
    EDGE_ARG,
    EDGE_ARG1,
    EDGE_ARG2,
    EDGE_SELF,
    NUM_EDGE_TYPES,
    FormulaGraphEncoder,
    FormulaVocabulary,
    decode,
    to_pyg_batch,
)
from laqbl_rl.ltl import parse, prop

PROPS = ("a", "b", "c", "d")
# token ids: PAD 0, true 1, false 2, not 3, and 4, or 5, next 6, eventually 7, always 8, until 9, a..d 10..13
T, FA, NOT, AND, OR, X, F, G, U, A, B, C, D = range(1, 14)


def test_vocabulary_ids():
    v = FormulaVocabulary(PROPS)
    assert v.size == 14 and v.propositions == PROPS
    assert [v.token(parse(s)) for s in ("true", "false", "a", "d")] == [T, FA, A, D]
    ops = {"!a": NOT, "a & b": AND, "a | b": OR, "X a": X, "F a": F, "G a": G, "a U b": U}
    assert {s: v.token(parse(s)) for s in ops} == ops
    assert FormulaVocabulary(("d", "a")).token(prop("d")) == 10  # order of the propositions matters
    assert (EDGE_SELF, EDGE_ARG, EDGE_ARG1, EDGE_ARG2, NUM_EDGE_TYPES) == (0, 1, 2, 3, 4)
    with pytest.raises(ValueError, match="duplicate"):
        FormulaVocabulary(("a", "a"))


def test_encode_by_hand():
    enc = FormulaGraphEncoder(PROPS, max_nodes=16)
    tokens, parents, types = enc.encode(parse("F(a & F b) | F(c & F d)"))
    assert (tokens.dtype, parents.dtype, types.dtype) == (torch.int16, torch.int16, torch.int8)
    assert tokens.shape == parents.shape == types.shape == (16,)
    # node:      0   1  2    3  4  5  6  7    8  9  10  (pre-order; 11..15 are padding)
    #            |   F  &    a  F  b  F  &    c  F  d
    pad = [0] * 5
    assert tokens.tolist() == [OR, F, AND, A, F, B, F, AND, C, F, D] + pad
    assert parents.tolist() == [-1, 0, 1, 2, 2, 4, 0, 6, 7, 7, 9] + [-1] * 5
    assert types.tolist() == [0, EDGE_ARG1, EDGE_ARG, EDGE_ARG1, EDGE_ARG2, EDGE_ARG] + [
        EDGE_ARG2, EDGE_ARG, EDGE_ARG1, EDGE_ARG2, EDGE_ARG] + pad  # fmt: skip


ROUND_TRIP = [
    "true",
    "false",
    "a",
    "!a",
    "X a",
    "G !b",
    "a U b",
    "!a U (b & X c)",
    "F(a & F b) | F(c & F d)",
    "G(a | !b) & (c U (X X d | false)) & F true",
    "(a U b) U (c U d)",
]


@pytest.mark.parametrize("text", ROUND_TRIP)
def test_decode_inverts_encode(text):
    enc = FormulaGraphEncoder(PROPS, max_nodes=32)
    f = parse(text)
    tokens, parents, types = enc.encode(f)
    assert decode(tokens, parents, types, enc.vocabulary) is f
    assert tokens[: f.size].tolist() == [enc.vocabulary.token(s) for s in f.subformulas()]
    assert (tokens[f.size :] == 0).all()


def test_decode_uses_ids_not_names():
    # proposition names may coincide with operator names ("and", "until" are valid identifiers)
    enc = FormulaGraphEncoder(("and", "until"))
    f = parse("and U (until & !and)")
    assert decode(*enc.encode(f), enc.vocabulary) is f


def test_decode_rejects_malformed():
    enc = FormulaGraphEncoder(PROPS, max_nodes=4)
    tokens, parents, types = (t.clone() for t in enc.encode(parse("a U b")))
    types[2] = EDGE_ARG1  # two left operands
    with pytest.raises(ValueError, match="edge types"):
        decode(tokens, parents, types, enc.vocabulary)


def three_graphs():
    enc = FormulaGraphEncoder(PROPS, max_nodes=4)
    return enc, enc.encode_batch([parse("a"), parse("!b"), parse("a U b")])


def test_encode_batch():
    enc, (tokens, parents, types) = three_graphs()
    assert tokens.shape == parents.shape == types.shape == (3, 4)
    assert (tokens.dtype, parents.dtype, types.dtype) == (torch.int16, torch.int16, torch.int8)
    assert tokens.tolist() == [[A, 0, 0, 0], [NOT, B, 0, 0], [U, A, B, 0]]
    assert enc.encode_batch([])[0].shape == (0, 4)


def test_to_pyg_batch_by_hand():
    _, (tokens, parents, types) = three_graphs()
    out = to_pyg_batch(tokens, parents, types)
    # concatenated nodes: 0 a | 1 !, 2 b | 3 U, 4 a, 5 b
    assert out.node_tokens.tolist() == [A, NOT, B, U, A, B]
    assert out.batch.tolist() == [0, 1, 1, 2, 2, 2]
    assert out.root_index.tolist() == [0, 1, 3]
    # the 6 self loops, then child -> parent: b -> !, a -> U, b -> U
    assert out.edge_index.tolist() == [[0, 1, 2, 3, 4, 5, 2, 4, 5], [0, 1, 2, 3, 4, 5, 1, 3, 3]]
    assert out.edge_type.tolist() == [0, 0, 0, 0, 0, 0, EDGE_ARG, EDGE_ARG1, EDGE_ARG2]
    for t in out:
        assert t.dtype == torch.int64
    # any integer dtype in, same result
    again = to_pyg_batch(tokens.long(), parents.int(), types.long())
    assert all(torch.equal(x, y) for x, y in zip(out, again))


def test_to_pyg_batch_matches_per_graph_reference():
    texts = ROUND_TRIP + ["a", "F(b U !c)"]
    enc = FormulaGraphEncoder(PROPS, max_nodes=24)
    out = to_pyg_batch(*enc.encode_batch([parse(s) for s in texts]))
    tokens, edges, roots, offset = [], [], [], 0
    for s in texts:  # reference, one graph at a time from the formula: a node's first operand comes
        f = parse(s)  # right after it in pre-order, its second operand after the first's subtree
        roots.append(offset)
        tokens += [enc.vocabulary.token(node) for node in f.subformulas()]
        stack = [(f, offset)]
        while stack:
            node, me = stack.pop()
            edges.append((me, me, EDGE_SELF))
            kinds = [EDGE_ARG] if len(node.args) == 1 else [EDGE_ARG1, EDGE_ARG2]
            child = me + 1
            for arg, kind in zip(node.args, kinds):
                edges.append((child, me, kind))
                stack.append((arg, child))
                child += arg.size
        offset += f.size
    assert out.node_tokens.tolist() == tokens
    assert out.root_index.tolist() == roots
    assert out.batch.tolist() == [g for g, s in enumerate(texts) for _ in range(parse(s).size)]
    assert sorted(zip(*out.edge_index.tolist(), out.edge_type.tolist())) == sorted(edges)


def test_messages_flow_child_to_parent():
    from torch_geometric.nn import SimpleConv

    enc = FormulaGraphEncoder(PROPS, max_nodes=8)
    out = to_pyg_batch(*enc.encode_batch([parse("F(a & X b)")]))  # F(0) &(1) a(2) X(3) b(4)
    assert (out.edge_index[0] >= out.edge_index[1]).all()  # source = child: later in pre-order
    x = torch.zeros(5, 1)
    x[4] = 1.0  # signal at the deepest leaf b
    conv = SimpleConv(aggr="sum")
    reached = []
    for _ in range(3):
        x = conv(x, out.edge_index)
        reached.append((x[:, 0] > 0).nonzero().flatten().tolist())
    # one hop per round, up the tree towards the root; the self loop keeps it; the sibling a never gets it
    assert reached == [[3, 4], [1, 3, 4], [0, 1, 3, 4]]


def test_rgcn_runs_on_batch():
    from torch_geometric.nn import RGCNConv

    enc = FormulaGraphEncoder(PROPS, max_nodes=32)
    out = to_pyg_batch(*enc.encode_batch([parse(s) for s in ROUND_TRIP]))
    x = torch.nn.Embedding(enc.vocabulary.size, 8)(out.node_tokens)
    h = RGCNConv(8, 16, num_relations=NUM_EDGE_TYPES)(x, out.edge_index, out.edge_type)
    assert h.shape == (sum(parse(s).size for s in ROUND_TRIP), 16)
    assert h[out.root_index].shape == (len(ROUND_TRIP), 16)


def test_to_pyg_batch_rejects_empty_graph():
    _, (tokens, parents, types) = three_graphs()
    tokens[1] = 0
    with pytest.raises(ValueError, match=r"graphs \[1\] have no root"):
        to_pyg_batch(tokens, parents, types)


def test_too_large_formula():
    enc = FormulaGraphEncoder(PROPS, max_nodes=4)
    with pytest.raises(ValueError, match=r"5 nodes.*limit of 4.*max_nodes=5"):
        enc.encode(parse("F(a & F b)"))
    assert enc.encode(parse("F(a & b)"))[0].tolist() == [F, AND, A, B]  # exactly max_nodes fits


def test_unknown_proposition():
    enc = FormulaGraphEncoder(PROPS)
    with pytest.raises(ValueError, match=r"\['zz'\] not in the vocabulary \('a', 'b', 'c', 'd'\)"):
        enc.encode(parse("F(a & zz)"))
    with pytest.raises(ValueError, match="zz"):
        enc.vocabulary.token(prop("zz"))


def test_cache_returns_identical_tensors():
    enc = FormulaGraphEncoder(PROPS, cache_size=2)
    first = enc.encode(parse("a U F b"))
    second = enc.encode(parse("a U F b"))  # parsed again: hash-consed to the same formula object
    assert all(x is y for x, y in zip(first, second))
    enc.encode(parse("a"))
    enc.encode(parse("b"))  # cache full: cleared, then refilled
    third = enc.encode(parse("a U F b"))
    assert third[0] is not first[0]
    assert all(torch.equal(x, y) for x, y in zip(first, third))


def test_encode_into_matches_encode():
    enc = FormulaGraphEncoder(PROPS, max_nodes=16)
    f = parse("G(a | !b) & (c U X d)")
    buf_tokens = torch.full((2, 3, 16), 99, dtype=torch.int16)  # [B, K, N] belief buffers, dirty
    buf_parents = torch.full((2, 3, 16), 99, dtype=torch.int16)
    buf_types = torch.full((2, 3, 16), 99, dtype=torch.int8)
    enc.encode_into(f, buf_tokens[1, 2], buf_parents[1, 2], buf_types[1, 2])
    for buf, ref in zip((buf_tokens, buf_parents, buf_types), enc.encode(f)):
        assert torch.equal(buf[1, 2], ref)
        assert (buf[0] == 99).all() and (buf[1, :2] == 99).all()  # only the target row was written


def test_pickle_drops_cache():
    import pickle

    enc = FormulaGraphEncoder(PROPS, max_nodes=8)
    f = parse("a U b")
    enc.encode(f)
    clone = pickle.loads(pickle.dumps(enc))
    assert clone._cache == {} and clone.max_nodes == 8
    assert torch.equal(clone.encode(f)[0], enc.encode(f)[0])


def test_ltl_core_does_not_import_torch():
    code = "import sys, laqbl_rl.ltl; assert 'torch' not in sys.modules, 'laqbl_rl.ltl imported torch'"
    subprocess.run([sys.executable, "-c", code], check=True)
