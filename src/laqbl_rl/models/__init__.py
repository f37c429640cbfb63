"""Neural networks of LAQBL (paper Sec. V, "Learning Action and Query policies Over Belief LTL"):
the belief-LTL embedding (Eq. 4), state encoders and the TorchRL actor-critic modules of the action
and query policies.

Section numbers follow the paper's LaTeX source (I Introduction ... IV Problem formulation, V LAQBL,
VI Experiments); equation numbers count its numbered equations (Eq. 4 = the belief-LTL embedding).

>>> from laqbl_rl.models import make_laqbl_policies
>>> nets = make_laqbl_policies(vocab_size=22, n_moves=4, state="grid")
>>> nets.action_keys
['action', 'query']
"""

from .actor_critic import (
    BELIEF_KEYS,
    LAQBLPolicies,
    StateBeliefEncoder,
    collection_actor,
    features_key,
    ltl2action_init_,
    make_actor_critic,
    make_laqbl_policies,
    make_state_encoder,
    value_operator,
)
from .belief_embedding import BeliefLTLEmbedding, unique_graphs
from .encoders import GridCNN, ImageCNN, RGCNRootEncoder
from .uncertain_head import ConfidenceGatedHead

__all__ = [
    "BELIEF_KEYS",
    "BeliefLTLEmbedding",
    "ConfidenceGatedHead",
    "GridCNN",
    "ImageCNN",
    "LAQBLPolicies",
    "RGCNRootEncoder",
    "StateBeliefEncoder",
    "collection_actor",
    "features_key",
    "ltl2action_init_",
    "make_actor_critic",
    "make_laqbl_policies",
    "make_state_encoder",
    "unique_graphs",
    "value_operator",
]
