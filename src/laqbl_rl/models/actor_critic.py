"""TorchRL actor-critic modules of LAQBL (Sec. V.A) with LTL2Action's heads (Sec. VI.B.2).

One policy = ``pi(a | s, e_b)`` (Sec. IV.B): a trunk ``concat(CNN(s), E_belief(Psi, b))``, an actor
MLP 64-64-64 ReLU -> logits and a critic MLP 64-64 tanh -> 1. As in LTL2Action's ``ACModel``, the
actor and critic of ONE policy share the trunk: TorchRL's ``ActorValueOperator``, whose trunk writes
``<key>_features`` and whose two heads read them (a PPO step runs the trunk once per minibatch, then
the loss on the heads).
LAQBL has two such policies with their own embeddings ``E^a_belief`` and ``E^q_belief`` (Sec. V.A:
"different functions ... of the same architecture for each policy"): :func:`make_laqbl_policies`
builds them with no parameter in common.

Keys (:mod:`laqbl_rl.keys`): every module reads ``observation`` and the five ``belief_*`` entries.
A policy on action key ``k`` writes ``k_logits``, ``k`` (int64) and ``k_log_prob``; its critic
writes ``k_value`` (``[*, 1]``); its trunk ``k_features`` (only inside a training step).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torch.distributions import Categorical
from torchrl.modules import ActorValueOperator, ProbabilisticActor, ValueOperator

from .. import keys
from ..methods import MethodSpec, method_spec
from .belief_embedding import BeliefLTLEmbedding
from .encoders import GridCNN, ImageCNN
from .uncertain_head import ConfidenceGatedHead

__all__ = [
    "BELIEF_KEYS", "LAQBLPolicies", "StateBeliefEncoder", "collection_actor", "critic_features_key", "features_key",
    "ltl2action_init_",
    "make_actor_critic", "make_laqbl_policies", "make_state_encoder", "value_operator",
]  # fmt: skip

#: the belief entries the models read, in :meth:`BeliefLTLEmbedding.forward`'s argument order.
BELIEF_KEYS = (keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES, keys.BELIEF_WEIGHTS,
               keys.BELIEF_MASK)  # fmt: skip


def ltl2action_init_(module: nn.Module) -> nn.Module:
    """LTL2Action's ``init_params`` (from torch-ac), applied to every ``Linear`` of ``module``: weights
    N(0, 1) with each output row scaled to unit norm, biases 0. An ``nn.Embedding`` gets the same init
    as the one-hot ``Linear`` it stands for (its table is that Linear's weight transposed). Convs keep
    PyTorch's default init, as in LTL2Action. Returns ``module``."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear):
                m.weight.normal_(0.0, 1.0)
                m.weight.div_(m.weight.norm(dim=1, keepdim=True))
                if m.bias is not None:
                    m.bias.zero_()
            elif isinstance(m, nn.Embedding):
                w = torch.randn(m.embedding_dim, m.num_embeddings)
                m.weight.copy_((w / w.norm(dim=1, keepdim=True)).T)
    return module


class StateBeliefEncoder(nn.Module):
    """The trunk of one policy: ``concat(state_encoder(s), E_belief(Psi, b))``, ``[*L, out_features]``.

    Forward arguments: the observation, then the five belief tensors (order of :data:`BELIEF_KEYS`).
    A plain module (no cache): :func:`make_actor_critic` wraps it in a ``TensorDictModule`` that writes
    the features to ``<action key>_features``, which the actor and critic heads read (TorchRL's
    ``ActorValueOperator``), so a PPO step computes it once per minibatch explicitly.

    ``belief_confidence=True`` (beyond the paper) appends one more feature, the belief's largest weight
    ``max_psi b(psi)`` (1 before any branching, 0.95 after an Expert reading, 0.5 after a Beginner's). Eq. 4's
    ``e_b`` is affine in ``b``, so the 0.5/0.5 belief's ``e_b`` is the midpoint of the two 0.95/0.05 ones: a
    head must bend to tell "unsure" from both "sure" readings; this feature makes it linear.

    ``privileged=True`` (beyond the paper; ``model.privileged_critic``): a seventh argument, ``truth_slot``
    (``keys.TRUTH_SLOT``, the hidden truth's slot), and two outputs: the features above (``out_features``,
    for the actor) and ``critic_features`` = those features followed by ``f(x_truth)``, the readout of the
    truth's own root feature (``critic_out_features``), for the critic alone. The actor's features do not
    depend on ``truth_slot`` (tested), so the policy never sees the truth; the critic's value, a baseline
    and bootstrap target of the training only, does.
    """

    def __init__(self, state_encoder: nn.Module, belief_embedding: BeliefLTLEmbedding,
                 belief_confidence: bool = False, privileged: bool = False):
        super().__init__()
        self.state_encoder = state_encoder
        self.belief_embedding = belief_embedding
        self.belief_confidence = bool(belief_confidence)
        self.privileged = bool(privileged)
        self.out_features = (int(state_encoder.out_features) + belief_embedding.out_features
                             + int(self.belief_confidence))
        self.critic_out_features = self.out_features + (belief_embedding.readout.out_features if privileged else 0)

    def forward(self, observation, tokens, parents, edge_types, weights, mask, truth_slot=None):
        if self.privileged:
            if truth_slot is None:
                raise ValueError("this trunk has a privileged critic (model.privileged_critic=true): it reads "
                                 f"{keys.TRUTH_SLOT!r}, which BeliefProgression writes; pass it")
            e_b, e_truth = self.belief_embedding.forward_with_truth(tokens, parents, edge_types, weights, mask,
                                                                    truth_slot)
        else:
            e_b = self.belief_embedding(tokens, parents, edge_types, weights, mask)
        parts = [self.state_encoder(observation), e_b]
        if self.belief_confidence:
            parts.append(weights.masked_fill(~mask, 0.0).amax(dim=-1, keepdim=True).to(e_b.dtype))
        features = torch.cat(parts, dim=-1)
        if self.privileged:
            return features, torch.cat([features, e_truth.to(features.dtype)], dim=-1)
        return features


def _mlp(in_features: int, hidden: Sequence[int], out_features: int, activation: type[nn.Module]):
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_features, width), activation()]
        in_features = width
    return nn.Sequential(*layers, nn.Linear(in_features, out_features))


def make_state_encoder(state: str) -> nn.Module:
    """``'grid'``: :class:`GridCNN` (13x7x7 float); ``'pipe'``: :class:`ImageCNN` (3x60x80 uint8)."""
    if state == "grid":
        return GridCNN()
    if state == "pipe":
        return ImageCNN(in_channels=3, height=60, width=80)
    raise ValueError(f"unknown state kind {state!r}: expected 'grid' or 'pipe'")


def features_key(action_key: str) -> str:
    """Where the trunk of the policy on ``action_key`` writes its features (``"action_features"``)."""
    return f"{action_key}_features"


def critic_features_key(action_key: str) -> str:
    """Where a trunk with a privileged critic writes the critic's features (``"action_critic_features"``)."""
    return f"{action_key}_critic_features"


def make_actor_critic(
    state_encoder_factory: Callable[[], nn.Module],
    vocab_size: int,
    n_actions: int,
    action_key: str,
    *,
    observation_key: str = keys.OBSERVATION,
    gnn_hidden: int = 32,
    gnn_layers: int = 8,
    embedding_dim: int = 32,
    actor_hidden: Sequence[int] = (64, 64, 64),
    critic_hidden: Sequence[int] = (64, 64),
    ltl2action_init: bool = True,
    belief_confidence: bool = False,
    top_branch_feature: bool = False,
    support_feature: bool = False,
    uncertain_head: float | None = None,
    privileged_critic: bool = False,
    spec=None,
) -> ActorValueOperator:
    """One policy ``pi(a | s, e_b)`` and its value function on one trunk, as TorchRL's
    ``ActorValueOperator(trunk, actor head, critic head)``.

    * ``.module[0]`` (the trunk): observation + belief keys -> ``f"{action_key}_features"``;
    * ``.get_policy_head()``: a ``ProbabilisticActor`` (``Categorical`` over ``f"{action_key}_logits"``,
      writes ``action_key`` and ``f"{action_key}_log_prob"``) reading the features;
    * ``.get_value_head()``: a ``ValueOperator`` writing ``f"{action_key}_value"`` from the features;
    * ``.get_policy_operator()`` / ``.get_value_operator()``: trunk then head.

    Args:
        state_encoder_factory: builds the state CNN (a module with ``out_features``), called once.
        vocab_size: ``FormulaVocabulary.size``.
        n_actions: size of the categorical action space.
        action_key: where the action goes (``"action"`` / ``"query"``).
        ltl2action_init: re-initialise every Linear/Embedding with :func:`ltl2action_init_`.
        belief_confidence: append the belief's largest weight to the trunk's features (beyond the paper:
            :class:`StateBeliefEncoder`).
        top_branch_feature: the belief embedding also outputs the heaviest branch's own embedding ``f(x_top)``
            (beyond the paper: :class:`~laqbl_rl.models.BeliefLTLEmbedding` ``top_branch``).
        support_feature: the belief embedding also outputs ``f(mean x_psi)``, every branch of the support at
            one weight (beyond the paper: :class:`~laqbl_rl.models.BeliefLTLEmbedding` ``support_mean``).
        uncertain_head: a second actor head for the decisions whose belief's largest weight is below this value
            (beyond the paper: :class:`~laqbl_rl.models.uncertain_head.ConfidenceGatedHead`); needs
            ``belief_confidence`` (the gate reads that feature). ``None``: one head, the paper's.
        privileged_critic: the critic head also reads ``f(x_truth)``, the hidden truth's embedding (beyond the
            paper: asymmetric actor-critic; :class:`StateBeliefEncoder` ``privileged``): the trunk reads
            ``keys.TRUTH_SLOT`` too and writes ``f"{action_key}_critic_features"``, which only the critic head
            reads; the actor head reads ``f"{action_key}_features"`` as before.
        spec: optional action spec for the ``ProbabilisticActor``.
    """
    if uncertain_head is not None and not belief_confidence:
        raise ValueError("uncertain_head gates the actor head on the belief's largest weight, the trunk's "
                         "belief_confidence feature: pass belief_confidence=True too")
    embedding = BeliefLTLEmbedding(vocab_size, hidden=gnn_hidden, out=embedding_dim, layers=gnn_layers,
                                   top_branch=top_branch_feature, support_mean=support_feature)
    trunk_net = StateBeliefEncoder(state_encoder_factory(), embedding, belief_confidence, privileged_critic)
    actor_net = _mlp(trunk_net.out_features, actor_hidden, n_actions, nn.ReLU)
    critic_net = _mlp(trunk_net.critic_out_features, critic_hidden, 1, nn.Tanh)
    if ltl2action_init:
        for m in (trunk_net, actor_net, critic_net):
            ltl2action_init_(m)
    if uncertain_head is not None:  # after the init: the two copies start equal
        actor_net = ConfidenceGatedHead(actor_net, uncertain_head)
    feats = features_key(action_key)
    logits_key = f"{action_key}_logits"
    critic_feats = critic_features_key(action_key) if privileged_critic else feats
    in_keys = [observation_key, *BELIEF_KEYS, *([keys.TRUTH_SLOT] if privileged_critic else [])]
    trunk = TensorDictModule(trunk_net, in_keys=in_keys, out_keys=list(dict.fromkeys([feats, critic_feats])))
    actor_head = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[feats], out_keys=[logits_key]),
        in_keys={"logits": logits_key},
        out_keys=[action_key],
        distribution_class=Categorical,
        return_log_prob=True,
        spec=spec,
    )
    critic_head = ValueOperator(critic_net, in_keys=[critic_feats], out_keys=[f"{action_key}_value"])
    return ActorValueOperator(trunk, actor_head, critic_head)


def collection_actor(policy: ActorValueOperator) -> TensorDictSequential:
    """Trunk then actor head, writing only the action, its log-prob and logits (not the features, which
    a collector would otherwise store at every step)."""
    head = policy.get_policy_head()
    return TensorDictSequential(policy.module[0], head, selected_out_keys=list(head.out_keys))


def value_operator(policy: ActorValueOperator) -> TensorDictSequential:
    """Trunk then critic head, writing only ``<key>_value``."""
    head = policy.get_value_head()
    return TensorDictSequential(policy.module[0], head, selected_out_keys=list(head.out_keys))


@dataclass
class LAQBLPolicies:
    """What :func:`make_laqbl_policies` builds.

    Attributes:
        action, query: the ``ActorValueOperator`` of ``pi^a`` (on ``"action"``) and of ``pi^q`` (on
            ``"query"``; ``None`` for a method without a query policy: the regular-query and query-as-action
            baselines), each trunk + actor head + critic head.
        action_actor, action_critic, query_actor, query_critic: trunk + head of each (what a collector
            or an evaluation runs: :func:`collection_actor`, :func:`value_operator`).
        policy: writes every action key (and log-prob) at every step (both actors in sequence).
    """

    action: ActorValueOperator
    query: ActorValueOperator | None
    action_actor: TensorDictSequential = field(init=False)
    action_critic: TensorDictSequential = field(init=False)
    query_actor: TensorDictSequential | None = field(init=False)
    query_critic: TensorDictSequential | None = field(init=False)
    policy: TensorDictModule = field(init=False)

    def __post_init__(self):
        self.action_actor, self.action_critic = collection_actor(self.action), value_operator(self.action)
        if self.query is None:
            self.query_actor = self.query_critic = None
            self.policy = self.action_actor
        else:
            self.query_actor, self.query_critic = collection_actor(self.query), value_operator(self.query)
            self.policy = TensorDictSequential(self.action_actor, self.query_actor)

    @property
    def action_keys(self) -> list[str]:
        return [keys.ACTION] if self.query is None else [keys.ACTION, keys.QUERY]

    @property
    def operators(self) -> dict[str, ActorValueOperator]:
        """``{action key: ActorValueOperator}`` of the policies built."""
        return {k: op for k, op in ((keys.ACTION, self.action), (keys.QUERY, self.query)) if op is not None}

    @property
    def actors(self) -> dict[str, TensorDictSequential]:
        """``{action key: trunk + actor head}`` of the policies built (what a collector runs)."""
        out = {keys.ACTION: self.action_actor}
        if self.query_actor is not None:
            out[keys.QUERY] = self.query_actor
        return out


def make_laqbl_policies(
    vocab_size: int,
    n_moves: int = 4,
    state: str | Callable[[], nn.Module] = "grid",
    *,
    method: str | MethodSpec = "ours",
    **kwargs,
) -> LAQBLPolicies:
    """Build the policies that ``method`` trains (:meth:`~laqbl_rl.methods.MethodSpec.actors`), each with
    its own trunk (belief embedding ``E^a`` / ``E^q`` and CNN), in the spec's order.

    * ``ours`` / ``ltl2action``: ``pi^a`` with ``n_moves`` actions on ``"action"``, ``pi^q`` with 2 on
      ``"query"`` (1 = query the detector); ``policy`` writes ``action, action_log_prob, query,
      query_log_prob`` every step (the environment's ``phase`` decides which one acts; a TorchRL
      collector needs both keys at every step).
    * ``regular_query``: ``pi^a`` alone (every query step queries); ``policy`` is that actor.
    * ``query_action``: one actor over ``n_moves + 1`` actions on ``"action"`` (the last one = query).

    ``state``: ``'grid'``, ``'pipe'`` or a factory of a state encoder. ``kwargs`` go to
    :func:`make_actor_critic`.
    """
    factory = state if callable(state) else (lambda: make_state_encoder(state))
    nets = {key: make_actor_critic(factory, vocab_size, n, key, **kwargs)
            for key, (_phase, n) in method_spec(method).actors(n_moves).items()}
    return LAQBLPolicies(nets[keys.ACTION], nets.get(keys.QUERY))
