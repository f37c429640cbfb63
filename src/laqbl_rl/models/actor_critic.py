"""TorchRL actor-critic modules of LAQBL (Sec. V.A) with LTL2Action's heads (Sec. VI.B.2).

One policy = ``pi(a | s, e_b)`` (Sec. IV.B): a trunk ``concat(CNN(s), E_belief(Psi, b))``, an actor
MLP 64-64-64 ReLU -> logits and a critic MLP 64-64 tanh -> 1. As in LTL2Action's ``ACModel``, the
actor and critic of ONE policy share the trunk (the same module instance, so the same parameters).
LAQBL has two such policies with their own embeddings ``E^a_belief`` and ``E^q_belief`` (Sec. V.A:
"different functions ... of the same architecture for each policy"): :func:`make_laqbl_policies`
builds them with no parameter in common.

Keys (:mod:`laqbl_rl.keys`): every module reads ``observation`` and the five ``belief_*`` entries.
A policy on action key ``k`` writes ``k_logits``, ``k`` (int64) and ``k_log_prob``; its critic
writes ``k_value`` (``[*, 1]``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torch.distributions import Categorical
from torchrl.modules import ProbabilisticActor, ValueOperator

from .. import keys
from .belief_embedding import BeliefLTLEmbedding
from .encoders import GridCNN, ImageCNN

__all__ = [
    "BELIEF_KEYS", "LAQBLPolicies", "StateBeliefEncoder", "ltl2action_init_", "make_actor_critic",
    "make_laqbl_policies", "make_state_encoder",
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

    The actor and the critic of one policy share this trunk, and a PPO loss calls both on the same
    minibatch: the trunk remembers its last call, and a second call on the very same input tensors
    (same objects, unmodified) with unchanged parameters and the same grad mode returns the same output
    (the graph is shared, so gradients from both heads flow into it once). The cache holds the inputs,
    so their ids cannot be reused while it lives, and a backward pass through the output clears it
    (after a backward the graph is freed and must not be handed out again).
    """

    def __init__(self, state_encoder: nn.Module, belief_embedding: BeliefLTLEmbedding):
        super().__init__()
        self.state_encoder = state_encoder
        self.belief_embedding = belief_embedding
        self.out_features = int(state_encoder.out_features) + belief_embedding.out_features
        self._last: tuple | None = None

    def _key(self, inputs) -> tuple:
        return (torch.is_grad_enabled(), self.training, tuple((id(x), x._version) for x in inputs),
                tuple(p._version for p in self.parameters()))

    def forward(self, observation, tokens, parents, edge_types, weights, mask) -> torch.Tensor:
        inputs = (observation, tokens, parents, edge_types, weights, mask)
        key = self._key(inputs)
        if self._last is not None and self._last[0] == key:
            return self._last[2]
        e_b = self.belief_embedding(tokens, parents, edge_types, weights, mask)
        out = torch.cat([self.state_encoder(observation), e_b], dim=-1)
        self._last = (key, inputs, out)
        if out.requires_grad:
            out.register_hook(self._forget)
        return out

    def _forget(self, grad):
        self._last = None


class _Head(nn.Module):
    """``head(trunk(*inputs))``; the trunk instance may be shared by several heads."""

    def __init__(self, trunk: nn.Module, head: nn.Module):
        super().__init__()
        self.trunk = trunk
        self.head = head

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(*inputs))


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
    spec=None,
) -> tuple[ProbabilisticActor, ValueOperator]:
    """One policy ``pi(a | s, e_b)`` and its value function, sharing one fresh trunk.

    Args:
        state_encoder_factory: builds the state CNN (a module with ``out_features``), called once.
        vocab_size: ``FormulaVocabulary.size``.
        n_actions: size of the categorical action space.
        action_key: where the action goes (``"action"`` / ``"query"``).
        ltl2action_init: re-initialise every Linear/Embedding with :func:`ltl2action_init_`.
        spec: optional action spec for the ``ProbabilisticActor``.

    Returns:
        ``(actor, critic)``: a ``ProbabilisticActor`` (``Categorical`` over ``f"{action_key}_logits"``,
        writes ``action_key`` and ``f"{action_key}_log_prob"``) and a ``ValueOperator`` writing
        ``f"{action_key}_value"``.
    """
    embedding = BeliefLTLEmbedding(vocab_size, hidden=gnn_hidden, out=embedding_dim, layers=gnn_layers)
    trunk = StateBeliefEncoder(state_encoder_factory(), embedding)
    actor_net = _Head(trunk, _mlp(trunk.out_features, actor_hidden, n_actions, nn.ReLU))
    critic_net = _Head(trunk, _mlp(trunk.out_features, critic_hidden, 1, nn.Tanh))
    if ltl2action_init:
        ltl2action_init_(actor_net)
        ltl2action_init_(critic_net.head)  # the trunk was initialised once above
    in_keys = [observation_key, *BELIEF_KEYS]
    logits_key = f"{action_key}_logits"
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=in_keys, out_keys=[logits_key]),
        in_keys={"logits": logits_key},
        out_keys=[action_key],
        distribution_class=Categorical,
        return_log_prob=True,
        spec=spec,
    )
    critic = ValueOperator(critic_net, in_keys=in_keys, out_keys=[f"{action_key}_value"])
    return actor, critic


@dataclass
class LAQBLPolicies:
    """What :func:`make_laqbl_policies` builds.

    Attributes:
        action_actor, action_critic: ``pi^a`` on ``"action"`` and its value ``"action_value"``.
        query_actor, query_critic: ``pi^q`` on ``"query"`` / ``"query_value"``; ``None`` for the
            query-as-action baseline.
        policy: what a collector runs: writes every action key (and log-prob) at every step.
    """

    action_actor: ProbabilisticActor
    action_critic: ValueOperator
    query_actor: ProbabilisticActor | None
    query_critic: ValueOperator | None
    policy: TensorDictModule

    @property
    def action_keys(self) -> list[str]:
        return [keys.ACTION] if self.query_actor is None else [keys.ACTION, keys.QUERY]


def make_laqbl_policies(
    vocab_size: int,
    n_moves: int = 4,
    state: str | Callable[[], nn.Module] = "grid",
    *,
    query_as_action: bool = False,
    **kwargs,
) -> LAQBLPolicies:
    """Build LAQBL's action and query policies (independent trunks ``E^a``, ``E^q`` and CNNs).

    * default: ``pi^a`` with ``n_moves`` actions on ``"action"``, ``pi^q`` with 2 on ``"query"``
      (1 = query the detector); ``policy`` is ``TensorDictSequential(pi^a, pi^q)`` writing
      ``action, action_log_prob, query, query_log_prob`` every step (the environment's ``phase``
      decides which one acts; a TorchRL collector needs both keys at every step).
    * ``query_as_action=True``: the baseline with one actor over ``n_moves + 1`` actions on
      ``"action"`` (the last one = query); ``policy`` is that actor.

    ``state``: ``'grid'``, ``'pipe'`` or a factory of a state encoder. ``kwargs`` go to
    :func:`make_actor_critic`.
    """
    factory = state if callable(state) else (lambda: make_state_encoder(state))
    if query_as_action:
        actor, critic = make_actor_critic(factory, vocab_size, n_moves + 1, keys.ACTION, **kwargs)
        return LAQBLPolicies(actor, critic, None, None, actor)
    actor_a, critic_a = make_actor_critic(factory, vocab_size, n_moves, keys.ACTION, **kwargs)
    actor_q, critic_q = make_actor_critic(factory, vocab_size, 2, keys.QUERY, **kwargs)
    return LAQBLPolicies(actor_a, critic_a, actor_q, critic_q, TensorDictSequential(actor_a, actor_q))
