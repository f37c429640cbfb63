"""TorchRL transforms that turn any env with a labeling function into a belief taskable MDP (paper
Section IV): :class:`EventDetector` -> a query transform (:class:`QueryTurns` or :class:`QueryAsAction`)
-> :class:`BeliefProgression`.

The env underneath must write ``labels`` (bool [B,P]: the propositions true in the current state).
This package imports nothing from ``laqbl_rl.envs``, ``models`` or ``training`` (only the pure-Python core
and the phase constants of ``laqbl_rl.methods``, which imports none of them either): other TorchRL
projects can stack it on their own envs (see README, "Using the transforms on your own env").
"""

from .belief_progression import BeliefProgression, belief_transform_of
from .event_detector import ACCURACY, BEGINNER, DETECTOR_KINDS, EXPERT, PERFECT, EventDetector
from .labels import LabelingFunction
from .query import QueryAsAction, QueryTurns

__all__ = [
    "ACCURACY",
    "BEGINNER",
    "DETECTOR_KINDS",
    "EXPERT",
    "PERFECT",
    "BeliefProgression",
    "belief_transform_of",
    "EventDetector",
    "LabelingFunction",
    "QueryAsAction",
    "QueryTurns",
]
