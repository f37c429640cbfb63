"""laqbl_rl.models: R-GCN encoder, belief-LTL embedding (paper Eq. 4), CNNs and the TorchRL policies."""

import pytest
import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.graphs import FormulaGraphEncoder, to_pyg_batch
from laqbl_rl.ltl import parse
from laqbl_rl.models import (
    BeliefLTLEmbedding,
    GridCNN,
    ImageCNN,
    RGCNRootEncoder,
    belief_embedding,
    make_actor_critic,
    make_laqbl_policies,
    unique_graphs,
)

PROPS = tuple("abcdefghijkl")
ENC = FormulaGraphEncoder(PROPS, max_nodes=64)
VOCAB = ENC.vocabulary.size
FORMULAS = [parse(s) for s in (
    "F(a & F b) | F(c & F d)", "F b | F(c & F d)", "F(a & F b) | F d", "F d", "F b", "!a U b",
    "!e U (f & F g)", "F(h & F(i & F j)) | F k", "G !l & F a", "X a", "true", "(!a U b) & F(c | d)",
)]  # fmt: skip
POOL = ENC.encode_batch(FORMULAS)  # 3 x [12, 64]


def fake_beliefs(lead, k=4, seed=0):
    """Belief tensors as BeliefProgression writes them (keys.py shapes/dtypes), slots filled from
    the front, formulas drawn from FORMULAS (so they repeat heavily across samples and slots)."""
    g = torch.Generator().manual_seed(seed)
    idx = torch.randint(0, len(FORMULAS), (*lead, k), generator=g)
    filled = torch.randint(1, k + 1, (*lead, 1), generator=g)
    mask = torch.arange(k).expand(*lead, k) < filled
    tokens, parents, edge_types = (t[idx].clone() for t in POOL)
    tokens[~mask], parents[~mask], edge_types[~mask] = 0, -1, 0
    weights = torch.rand(*lead, k, generator=g) * mask
    weights = weights / weights.sum(-1, keepdim=True)
    return tokens, parents, edge_types, weights.float(), mask


def naive_embedding(emb, tokens, parents, edge_types, weights, mask):
    """Eq. (4) slot by slot: one R-GCN pass per (sample, slot), no deduplication."""
    k, n = weights.shape[-1], tokens.shape[-1]
    t, p, e = (x.reshape(-1, k, n) for x in (tokens, parents, edge_types))
    w, m = weights.reshape(-1, k), mask.reshape(-1, k)
    out = []
    for s in range(w.shape[0]):
        acc = torch.zeros(emb.gnn.out_features)
        for j in range(k):
            if m[s, j]:
                acc = acc + w[s, j] * emb.gnn(to_pyg_batch(t[s, j][None], p[s, j][None], e[s, j][None]))[0]
        out.append(emb.readout(acc))
    return torch.stack(out).reshape(*weights.shape[:-1], -1)


def fake_td(lead, state="grid", k=4, seed=0):
    tokens, parents, edge_types, weights, mask = fake_beliefs(lead, k=k, seed=seed)
    if state == "grid":
        obs = (torch.rand(*lead, 13, 7, 7) < 0.1).float()
    else:
        obs = torch.randint(0, 256, (*lead, 3, 60, 80), dtype=torch.uint8)
    return TensorDict({
        keys.OBSERVATION: obs, keys.BELIEF_TOKENS: tokens, keys.BELIEF_PARENTS: parents,
        keys.BELIEF_EDGE_TYPES: edge_types, keys.BELIEF_WEIGHTS: weights, keys.BELIEF_MASK: mask,
        keys.PHASE: torch.randint(0, 2, lead),
    }, batch_size=lead)  # fmt: skip


@pytest.fixture
def emb():
    torch.manual_seed(0)
    return BeliefLTLEmbedding(VOCAB)


# -- R-GCN and belief embedding ----------------------------------------------------------------------


def test_rgcn_root_features_do_not_depend_on_the_batch():
    torch.manual_seed(0)
    gnn = RGCNRootEncoder(VOCAB)
    together = gnn(to_pyg_batch(*POOL))
    assert together.shape == (len(FORMULAS), 32)
    alone = torch.cat([gnn(to_pyg_batch(*(t[i : i + 1] for t in POOL))) for i in range(len(FORMULAS))])
    torch.testing.assert_close(together, alone, atol=1e-6, rtol=1e-5)
    assert together.abs().max() <= 1.0  # tanh output
    assert not torch.allclose(together[0], together[1])


def test_unique_graphs_reconstructs_rows():
    tokens, parents, edge_types, _, mask = fake_beliefs((16,), k=4)
    rows = [x.reshape(-1, 64)[mask.reshape(-1)] for x in (tokens, parents, edge_types)]
    u_tok, u_par, u_et, inverse = unique_graphs(*rows)
    n = u_tok.shape[1]
    assert u_tok.shape[0] == len({tuple(r.tolist()) for r in rows[0]}) <= len(FORMULAS)
    for full, uniq in zip(rows, (u_tok, u_par, u_et)):
        assert torch.equal(uniq[inverse], full[:, :n].long())
        assert bool((full[:, n:] == full[:1, n:]).all())  # the cut columns are padding only


def test_unique_graphs_is_exact_when_every_row_hash_collides(monkeypatch):
    tokens, parents, edge_types, _, mask = fake_beliefs((16,), k=4)
    rows = [x.reshape(-1, 64)[mask.reshape(-1)] for x in (tokens, parents, edge_types)]
    hashed = unique_graphs(*rows)
    # all multipliers 0: every row hashes to 0, the check finds the collision and the row sort takes over
    monkeypatch.setattr(belief_embedding, "_row_hash_coefficients",
                        lambda n, device: torch.zeros(n, dtype=torch.int64, device=device))
    u_tok, u_par, u_et, inverse = unique_graphs(*rows)
    assert u_tok.shape[0] == hashed[0].shape[0] > 1
    n = u_tok.shape[1]
    for full, uniq in zip(rows, (u_tok, u_par, u_et)):
        assert torch.equal(uniq[inverse], full[:, :n].long())
    # what the collision falls back to is the row sort itself
    for got, ref in zip((u_tok, u_par, u_et, inverse), unique_graphs(*rows, by="sort")):
        assert torch.equal(got, ref)
    with pytest.raises(ValueError, match="choose 'hash' or 'sort'"):
        unique_graphs(*rows, by="set")


def test_hash_dedup_gives_the_embedding_of_the_row_sort(emb, monkeypatch):
    """The unique rows come in the hashes' order instead of the sorted one: e_b is the same, to the bit, as with
    ``torch.unique(dim=0)`` (what the deduplication was before), its gradients to float rounding."""
    beliefs = fake_beliefs((64,), k=8, seed=3)

    def run():
        emb.zero_grad()
        out = emb(*beliefs)
        out.square().sum().backward()
        return out.detach(), [p.grad.clone() for p in emb.parameters()]

    hashed, hashed_grads = run()
    monkeypatch.setattr(belief_embedding, "unique_graphs", lambda *rows: unique_graphs(*rows, by="sort"))
    sorted_, sorted_grads = run()
    assert torch.equal(hashed, sorted_)
    # the weight gradients sum over the nodes, which now come in another order: equal up to float rounding
    for a, b in zip(hashed_grads, sorted_grads):
        assert (a - b).abs().max() <= 1e-5 * a.abs().max()


@pytest.mark.parametrize("lead", [(5,), (3, 4)])
def test_embedding_shapes_and_leading_dims(emb, lead):
    beliefs = fake_beliefs(lead, k=4)
    e_b = emb(*beliefs)
    assert e_b.shape == (*lead, 32) and e_b.dtype == torch.float32
    flat = emb(*(x.reshape(-1, *x.shape[len(lead) :]) for x in beliefs))
    torch.testing.assert_close(e_b.reshape(-1, 32), flat)


@pytest.mark.parametrize("lead", [(7,), (2, 5)])
def test_dedup_equals_naive_per_slot_loop_values_and_gradients(emb, lead):
    beliefs = fake_beliefs(lead, k=8, seed=1)
    calls = []
    hook = emb.gnn.register_forward_hook(lambda m, args, out: calls.append(out.shape[0]))
    fast = emb(*beliefs)
    hook.remove()
    slots = int(beliefs[-1].sum())
    assert calls == [len({tuple(r.tolist()) for r in beliefs[0][beliefs[-1]]})] and calls[0] < slots
    torch.testing.assert_close(fast, naive_embedding(emb, *beliefs), atol=1e-5, rtol=1e-5)
    grads = []
    for fn in (emb, lambda *b: naive_embedding(emb, *b)):
        emb.zero_grad()
        (fn(*beliefs) ** 2).sum().backward()
        grads.append([p.grad.clone() for p in emb.parameters()])
    for g_fast, g_naive in zip(*grads):
        torch.testing.assert_close(g_fast, g_naive, atol=1e-4, rtol=1e-4)


def test_single_formula_at_weight_one_is_ltl2action_embedding(emb):
    k = 4
    tokens = torch.zeros(len(FORMULAS), k, 64, dtype=torch.int16)
    parents = torch.full_like(tokens, -1)
    edge_types = torch.zeros(len(FORMULAS), k, 64, dtype=torch.int8)
    slot = 2  # any slot; the others hold junk and are masked out
    tokens[:, slot], parents[:, slot], edge_types[:, slot] = POOL
    tokens[:, 0] = 13
    weights = torch.zeros(len(FORMULAS), k)
    weights[:, slot], weights[:, 0] = 1.0, 5.0
    mask = torch.zeros(len(FORMULAS), k, dtype=torch.bool)
    mask[:, slot] = True
    expected = emb.readout(emb.gnn(to_pyg_batch(*POOL)))  # f(x_psi)
    torch.testing.assert_close(emb(tokens, parents, edge_types, weights, mask), expected)


def test_embedding_is_affine_average_of_formula_embeddings(emb):
    tokens, parents, edge_types, weights, mask = fake_beliefs((6,), k=4, seed=3)
    per_formula = {tuple(r.tolist()): emb.readout(emb.gnn(to_pyg_batch(r[None], p[None], e[None])))[0]
                   for r, p, e in zip(tokens[mask], parents[mask], edge_types[mask])}  # fmt: skip
    e_b = emb(tokens, parents, edge_types, weights, mask)
    for s in range(6):
        want = sum(w * per_formula[tuple(t.tolist())] for t, w, m in zip(tokens[s], weights[s], mask[s]) if m)
        torch.testing.assert_close(e_b[s], want, atol=1e-5, rtol=1e-5)  # sum b = 1 and f affine


def test_permuting_slots_does_not_change_embedding(emb):
    beliefs = fake_beliefs((3, 4), k=6, seed=4)
    perm = torch.randperm(6, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(emb(*(x[:, :, perm] for x in beliefs)), emb(*beliefs), atol=1e-6, rtol=1e-5)


def test_masked_slots_are_ignored(emb):
    tokens, parents, edge_types, weights, mask = fake_beliefs((8,), k=5, seed=5)
    ref = emb(tokens, parents, edge_types, weights, mask)
    g = torch.Generator().manual_seed(1)
    t2, p2, e2, w2 = tokens.clone(), parents.clone(), edge_types.clone(), weights.clone()
    t2[~mask] = torch.randint(0, 200, t2[~mask].shape, generator=g, dtype=torch.int16)  # junk
    p2[~mask] = torch.randint(-1, 64, p2[~mask].shape, generator=g, dtype=torch.int16)
    e2[~mask] = 7
    w2[~mask] = 3.0
    torch.testing.assert_close(emb(t2, p2, e2, w2, mask), ref)


def test_empty_belief_gives_readout_of_zero(emb):
    tokens, parents, edge_types, weights, mask = fake_beliefs((2, 3), k=4)
    mask = torch.zeros_like(mask)
    out = emb(tokens, parents, edge_types, weights, mask)
    torch.testing.assert_close(out, emb.readout.bias.expand(2, 3, 32))
    with pytest.raises(ValueError):
        emb(tokens, parents, edge_types, weights[..., :3], mask[..., :3])


# -- CNNs -------------------------------------------------------------------------------------------


def test_grid_cnn_shapes():
    cnn = GridCNN()
    assert cnn.out_features == 1024
    assert cnn(torch.rand(5, 13, 7, 7)).shape == (5, 1024)
    x = torch.rand(2, 3, 13, 7, 7)
    torch.testing.assert_close(cnn(x), cnn(x.reshape(6, 13, 7, 7)).reshape(2, 3, 1024))
    with pytest.raises(ValueError):
        cnn(torch.rand(5, 7, 7, 13))  # channels last


def test_image_cnn_uint8_scaling_and_shape():
    cnn = ImageCNN()
    assert cnn.out_features == 64 * 4 * 6
    img = torch.randint(0, 256, (2, 3, 3, 60, 80), dtype=torch.uint8)
    out = cnn(img)
    assert out.shape == (2, 3, cnn.out_features)
    torch.testing.assert_close(out, cnn(img.float() / 255.0))
    assert ImageCNN(in_channels=1, height=84, width=84).out_features == 64 * 7 * 7


# -- TorchRL actor-critic modules ----------------------------------------------------------------------


def _ptrs(module):
    return {p.data_ptr() for p in module.parameters()}


@pytest.mark.parametrize("lead", [(6,), (2, 3)])
def test_combined_policy_writes_both_action_keys(lead):
    torch.manual_seed(0)
    nets = make_laqbl_policies(VOCAB, n_moves=4, state="grid")
    assert nets.action_keys == ["action", "query"]
    td = nets.policy(fake_td(lead))
    for key, n in (("action", 4), ("query", 2)):
        assert td[key].shape == lead and td[key].dtype == torch.int64
        assert bool(((td[key] >= 0) & (td[key] < n)).all())
        assert td[f"{key}_log_prob"].shape == lead and bool((td[f"{key}_log_prob"] <= 0).all())
        assert td[f"{key}_logits"].shape == (*lead, n)
    assert nets.action_critic(td)["action_value"].shape == (*lead, 1)
    assert nets.query_critic(td)["query_value"].shape == (*lead, 1)


def test_policies_share_no_parameters_but_actor_and_critic_share_the_trunk():
    nets = make_laqbl_policies(VOCAB)
    a = _ptrs(nets.action_actor) | _ptrs(nets.action_critic)
    q = _ptrs(nets.query_actor) | _ptrs(nets.query_critic)
    assert a.isdisjoint(q)
    trunk = nets.action.module[0]
    assert _ptrs(trunk) == _ptrs(nets.action_actor) & _ptrs(nets.action_critic)
    assert len(_ptrs(trunk)) == len(list(trunk.parameters())) > 0
    # the heads own the rest: actor head and critic head share nothing
    assert _ptrs(nets.action.get_policy_head()).isdisjoint(_ptrs(nets.action.get_value_head()))


def test_gradient_reaches_the_rgcn_from_actor_and_critic():
    torch.manual_seed(0)
    policy = make_actor_critic(GridCNN, VOCAB, 4, "action")
    trunk = policy.module[0].module
    conv = trunk.belief_embedding.gnn.conv
    td = policy.get_policy_operator()(fake_td((8,)))
    td["action_log_prob"].sum().backward()
    grads = [p.grad.abs().sum() for p in (*conv.parameters(), trunk.belief_embedding.gnn.embed.weight)]
    assert all(g > 0 for g in grads)
    policy.zero_grad()
    policy.get_value_operator()(td)["action_value"].sum().backward()
    assert conv.weight.grad.abs().sum() > 0


def test_collection_modules_do_not_write_the_features():
    nets = make_laqbl_policies(VOCAB)
    td = nets.policy(fake_td((4,)))
    assert "action_features" not in td.keys() and "query_features" not in td.keys()
    assert "action_features" not in nets.action_critic(td).keys()
    # the trunk alone writes them: [*, CNN out + embedding]
    feats = nets.action.module[0](fake_td((4,)))["action_features"]
    assert feats.shape == (4, nets.action.module[0].module.out_features)


def test_query_as_action_baseline_and_pipe_state():
    nets = make_laqbl_policies(VOCAB, n_moves=4, state="pipe", method="query_action")
    assert nets.query_actor is None and nets.action_keys == ["action"]
    td = nets.policy(fake_td((3,), state="pipe"))
    assert td["action_logits"].shape == (3, 5) and "query" not in td
    assert td["action_log_prob"].shape == (3,)


def test_ltl2action_init_and_ppo_loss_backward():
    """The training step's pattern: the trunk writes the features once, the loss runs on the two heads,
    and the gradient of both heads reaches the trunk."""
    from torchrl.objectives import ClipPPOLoss

    torch.manual_seed(0)
    policy = make_actor_critic(GridCNN, VOCAB, 4, "action")
    head = policy.get_policy_head().module[0].module
    torch.testing.assert_close(head[0].weight.norm(dim=1), torch.ones(64))
    assert bool((head[0].bias == 0).all())
    with torch.no_grad():
        td = policy.get_policy_operator()(fake_td((2, 4)))
    td["advantage"], td["value_target"] = torch.randn(2, 4, 1), torch.randn(2, 4, 1)
    loss = ClipPPOLoss(policy.get_policy_head(), policy.get_value_head(), entropy_coeff=0.01, critic_coeff=0.5)
    loss.set_keys(value="action_value")
    trunk = policy.module[0]
    calls = []
    trunk.module.belief_embedding.register_forward_hook(lambda *a: calls.append(1))
    out = loss(trunk(td))
    assert len(calls) == 1  # once for the actor head and the critic head
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    conv = trunk.module.belief_embedding.gnn.conv
    assert conv.weight.grad is not None and conv.weight.grad.abs().sum() > 0
    # the loss's heads are the policy's own modules: what the optimizer steps is what a checkpoint saves
    assert _ptrs(policy.get_policy_head()) <= _ptrs(loss)


def test_fused_rgcn_equals_torch_geometric_rgcnconv():
    """The default fused implementation computes what torch_geometric's RGCNConv computes (same params)."""
    from laqbl_rl.graphs import FormulaGraphEncoder, to_pyg_batch
    from laqbl_rl.ltl import parse
    from laqbl_rl.models.encoders import RGCNRootEncoder

    enc = FormulaGraphEncoder(tuple("abcdefghijkl"))
    fs = [parse(s) for s in ("F(a & F b) | F(c & F d)", "!a U (b & X c)", "G d", "a", "X (e U !f)")]
    graphs = to_pyg_batch(*enc.encode_batch(fs))
    torch.manual_seed(0)
    m = RGCNRootEncoder(22)
    with torch.no_grad():
        m.conv.bias.normal_()  # a non-zero bias, so that its handling is checked too
    fused = m(graphs)
    m.impl = "pyg"
    reference = m(graphs)
    assert torch.allclose(fused, reference, atol=1e-5)
    fused.sum().backward()
    g_fused = m.conv.weight.grad.clone()
    m.zero_grad()
    reference.sum().backward()
    assert torch.allclose(g_fused, m.conv.weight.grad, atol=1e-5)


def test_belief_confidence_feature_is_the_largest_filled_weight():
    """model.belief_confidence: the trunk's features gain one last column, max over filled slots of the
    belief weights (masked slots ignored, whatever they hold); the rest of the features is the paper's
    trunk unchanged; the config key reaches the models."""
    from laqbl_rl.models.actor_critic import StateBeliefEncoder
    from laqbl_rl.training import from_dict
    from laqbl_rl.training.build import build_models, make_env_for

    torch.manual_seed(0)
    paper = StateBeliefEncoder(GridCNN(), BeliefLTLEmbedding(VOCAB))
    conf = StateBeliefEncoder(paper.state_encoder, paper.belief_embedding, belief_confidence=True)
    td = fake_td((6,), k=4, seed=3)
    args = [td.get(k) for k in (keys.OBSERVATION, keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES,
                                keys.BELIEF_WEIGHTS, keys.BELIEF_MASK)]
    weights, mask = args[4].clone(), args[5]
    args[4] = torch.where(mask, weights, torch.full_like(weights, 7.0))  # junk in masked slots: ignored
    f_paper, f_conf = paper(*args), conf(*args)
    assert conf.out_features == paper.out_features + 1 == f_conf.shape[-1]
    assert torch.allclose(f_conf[:, :-1], f_paper)
    expected = torch.tensor([max(w for w, m in zip(ws, ms) if m) for ws, ms in zip(weights.tolist(), mask.tolist())])
    assert torch.allclose(f_conf[:, -1], expected)
    cfg = from_dict({"env": {"num_envs": 2}, "model": {"belief_confidence": True}})
    models = build_models(cfg, make_env_for(cfg, 2, 0))
    assert all(p.module[0].module.belief_confidence for p in models.policies.values())


def _assert_embedding_option_reaches_the_trunks(config_key: str, attribute: str) -> None:
    """``model.<config_key>=true`` builds every policy's trunk with the embedding option ``attribute`` on,
    32 features wider than the paper's."""
    from laqbl_rl.models.actor_critic import StateBeliefEncoder
    from laqbl_rl.training import from_dict
    from laqbl_rl.training.build import build_models, make_env_for

    cfg = from_dict({"env": {"num_envs": 2}, "model": {config_key: True}})
    models = build_models(cfg, make_env_for(cfg, 2, 0))
    trunks = [p.module[0].module for p in models.policies.values()]
    assert trunks and all(isinstance(t, StateBeliefEncoder) and getattr(t.belief_embedding, attribute) for t in trunks)
    assert all(t.out_features == t.state_encoder.out_features + 64 for t in trunks)


def test_top_branch_feature_is_the_heaviest_filled_slots_own_embedding():
    """model.top_branch_feature: the embedding's output gains f(x_top), the readout of the heaviest filled
    slot's formula (masked slots ignored whatever they hold; ties: the first slot); its first half is Eq. 4's
    e_b unchanged; gradients reach the R-GCN through both halves; a sample without a filled slot gets f(0);
    the config key reaches the models and widens the trunk."""
    torch.manual_seed(0)
    paper = BeliefLTLEmbedding(VOCAB)
    top = BeliefLTLEmbedding(VOCAB, top_branch=True)
    top.load_state_dict(paper.state_dict())  # the option adds no parameter
    tokens, parents, edge_types, weights, mask = fake_beliefs((9,), k=5, seed=7)
    perm = torch.tensor([3, 0, 4, 1, 2])  # heaviest slots not first
    tokens, parents, edge_types, weights, mask = (x[:, perm] for x in (tokens, parents, edge_types, weights, mask))
    weights = torch.where(mask, weights, torch.full_like(weights, 9.0))  # junk in masked slots
    weights[0] = torch.where(mask[0], torch.full_like(weights[0], 0.5), weights[0])  # a tie
    mask[1] = False  # no filled slot
    out = top(tokens, parents, edge_types, weights, mask)
    assert top.out_features == 64 == out.shape[-1]
    torch.testing.assert_close(out[:, :32], paper(tokens, parents, edge_types, weights, mask))
    for s in range(9):
        if not mask[s].any():
            torch.testing.assert_close(out[s, 32:], top.readout.bias)
            continue
        filled = [j for j in range(5) if mask[s, j]]
        j = max(filled, key=lambda j: (float(weights[s, j]), -j))  # heaviest, first on ties
        want = top.readout(top.gnn(to_pyg_batch(tokens[s, j][None], parents[s, j][None], edge_types[s, j][None])))[0]
        torch.testing.assert_close(out[s, 32:], want, atol=1e-5, rtol=1e-5)
    out[:, 32:].sum().backward()
    assert top.gnn.conv.weight.grad is not None and top.gnn.conv.weight.grad.abs().sum() > 0
    _assert_embedding_option_reaches_the_trunks("top_branch_feature", "top_branch")


def test_support_feature_is_the_unweighted_mean_of_the_filled_slots():
    """model.support_feature: the embedding's output gains f(mean x_psi), the readout of the unweighted mean of
    the filled slots' root features (masked slots and the weights ignored: a 0.05 branch counts as a 0.95 one),
    after e_b and f(x_top) when both options are on; a sample without a filled slot gets f(0); gradients reach
    the R-GCN through it; the config key reaches the models and widens the trunk."""
    torch.manual_seed(0)
    paper = BeliefLTLEmbedding(VOCAB)
    both = BeliefLTLEmbedding(VOCAB, top_branch=True, support_mean=True)
    support = BeliefLTLEmbedding(VOCAB, support_mean=True)
    both.load_state_dict(paper.state_dict())  # the options add no parameter
    support.load_state_dict(paper.state_dict())
    tokens, parents, edge_types, weights, mask = fake_beliefs((9,), k=5, seed=11)
    weights = torch.where(mask, weights, torch.full_like(weights, 9.0))  # junk in masked slots
    mask[2] = False  # no filled slot
    out = support(tokens, parents, edge_types, weights, mask)
    out_both = both(tokens, parents, edge_types, weights, mask)
    assert support.out_features == 64 == out.shape[-1] and both.out_features == 96 == out_both.shape[-1]
    e_b = paper(tokens, parents, edge_types, weights, mask)
    torch.testing.assert_close(out[:, :32], e_b)
    torch.testing.assert_close(out_both[:, :32], e_b)
    torch.testing.assert_close(out_both[:, 64:], out[:, 32:])  # the mean comes after f(x_top)
    for s in range(9):
        filled = [j for j in range(5) if mask[s, j]]
        if not filled:
            torch.testing.assert_close(out[s, 32:], support.readout.bias)
            continue
        x = support.gnn(to_pyg_batch(tokens[s, filled], parents[s, filled], edge_types[s, filled]))
        torch.testing.assert_close(out[s, 32:], support.readout(x.mean(0)), atol=1e-5, rtol=1e-5)
    # the weights do not enter the mean: scaling them changes e_b only
    scaled = support(tokens, parents, edge_types, weights * 0.1, mask)
    torch.testing.assert_close(scaled[:, 32:], out[:, 32:])
    assert not torch.allclose(scaled[:, :32], out[:, :32])
    out[:, 32:].sum().backward()
    assert support.gnn.conv.weight.grad is not None and support.gnn.conv.weight.grad.abs().sum() > 0
    _assert_embedding_option_reaches_the_trunks("support_feature", "support_mean")


def test_privileged_critic_reads_the_truth_and_the_actor_does_not():
    """model.privileged_critic: the embedding's f(x_truth) is the readout of the marked slot's own root feature
    (f(0) where none is marked), from the same pass as e_b; in an ActorValueOperator the actor's logits do not
    depend on truth_slot while the value does; the critic's features are the actor's followed by f(x_truth);
    gradients of the value reach the shared R-GCN; the config key reaches both policies of a built model."""
    from laqbl_rl.models import make_actor_critic
    from laqbl_rl.models.actor_critic import critic_features_key, features_key
    from laqbl_rl.training import from_dict
    from laqbl_rl.training.build import build_models, make_env_for

    torch.manual_seed(0)
    emb = BeliefLTLEmbedding(VOCAB)
    tokens, parents, edge_types, weights, mask = fake_beliefs((7,), k=4, seed=5)
    truth = torch.zeros_like(mask)
    for s in range(7):
        filled = mask[s].nonzero().squeeze(-1)
        if s != 3 and filled.numel():  # sample 3: no slot marked
            truth[s, filled[-1]] = True  # the lightest filled slot: not the one top_branch would pick
    e_b, e_truth = emb.forward_with_truth(tokens, parents, edge_types, weights, mask, truth)
    torch.testing.assert_close(e_b, emb(tokens, parents, edge_types, weights, mask))
    for s in range(7):
        if not truth[s].any():
            torch.testing.assert_close(e_truth[s], emb.readout.bias)
            continue
        j = int(truth[s].nonzero())
        want = emb.readout(emb.gnn(to_pyg_batch(tokens[s, j][None], parents[s, j][None], edge_types[s, j][None])))[0]
        torch.testing.assert_close(e_truth[s], want, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="truth_slot"):
        emb.forward_with_truth(tokens, parents, edge_types, weights, mask, truth[:, :2])

    policy = make_actor_critic(GridCNN, VOCAB, 4, keys.ACTION, privileged_critic=True)
    td = fake_td((7,), k=4, seed=5)
    td.set(keys.TRUTH_SLOT, truth)
    other = td.clone()
    other.set(keys.TRUTH_SLOT, torch.roll(truth, 1, dims=-1) & other.get(keys.BELIEF_MASK))
    a, b = policy.get_policy_operator()(td.clone()), policy.get_policy_operator()(other.clone())
    torch.testing.assert_close(a.get(f"{keys.ACTION}_logits"), b.get(f"{keys.ACTION}_logits"))
    va, vb = policy.get_value_operator()(td.clone()), policy.get_value_operator()(other.clone())
    assert not torch.allclose(va.get(f"{keys.ACTION}_value"), vb.get(f"{keys.ACTION}_value"))
    feats, critic = va.get(features_key(keys.ACTION)), va.get(critic_features_key(keys.ACTION))
    trunk = policy.module[0].module
    assert critic.shape[-1] == trunk.critic_out_features == trunk.out_features + 32 == feats.shape[-1] + 32
    torch.testing.assert_close(critic[:, : feats.shape[-1]], feats)
    va.get(f"{keys.ACTION}_value").sum().backward()
    assert trunk.belief_embedding.gnn.conv.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="truth_slot"):
        trunk(*[td.get(k) for k in (keys.OBSERVATION, keys.BELIEF_TOKENS, keys.BELIEF_PARENTS,
                                    keys.BELIEF_EDGE_TYPES, keys.BELIEF_WEIGHTS, keys.BELIEF_MASK)])

    cfg = from_dict({"env": {"num_envs": 2}, "model": {"privileged_critic": True}})
    models = build_models(cfg, make_env_for(cfg, 2, 0))
    trunks = [p.module[0] for p in models.policies.values()]
    assert len(trunks) == 2 and all(keys.TRUTH_SLOT in t.in_keys and t.module.privileged for t in trunks)
    plain = build_models(from_dict({"env": {"num_envs": 2}}), make_env_for(cfg, 2, 0))
    assert all(keys.TRUTH_SLOT not in p.module[0].in_keys for p in plain.policies.values())
