"""The four methods of the paper's comparison (Section V.B.3) as data: one :class:`MethodSpec` each, read
by the env factories (which query transform, which belief), the model builder and the trainer (which
actors, on which phase), so that a method's definition is in one place.

=================  ==========================================================  ============  ============
method             query transform                                             belief        actors
=================  ==========================================================  ============  ============
``ours``           ``QueryTurns`` (a query policy decides on query steps)      Eq. 2         action, query
``ltl2action``     ``QueryTurns`` (a query policy decides on query steps)      most likely   action, query
``regular_query``  ``QueryTurns(query_policy=False)`` (every query step)       Eq. 2         action
``query_action``   ``QueryAsAction`` (the moves + a "query" action)            Eq. 2         action (+1)
=================  ==========================================================  ============  ============

Phases (the ``phase`` observation of ``QueryTurns``): :data:`MOVE_PHASE` (0, the action policy's move
reaches the env) and :data:`QUERY_PHASE` (1, the query policy decides whether the detector is queried).

This module imports nothing from ``laqbl_rl.envs``, ``models`` or ``training`` (they all import it), and
only :mod:`laqbl_rl.keys` at import time; :meth:`MethodSpec.query_transform` imports the transforms when
called (``laqbl_rl.transforms`` imports the phase constants from here).
"""

from __future__ import annotations

from dataclasses import dataclass

from . import keys

__all__ = [
    "METHODS",
    "METHOD_SPECS",
    "MOVE_PHASE",
    "N_QUERY_DECISIONS",
    "QUERY_AS_ACTION",
    "QUERY_PHASE",
    "QUERY_TURNS",
    "MethodSpec",
    "method_spec",
]

MOVE_PHASE = 0  #: ``phase`` of a move step: the action policy acts, its move reaches the base env
QUERY_PHASE = 1  #: ``phase`` of a query step: the agent stays, the query policy decides (1 = query)
N_QUERY_DECISIONS = 2  #: the query policy's actions: 0 do not query, 1 query the detector

QUERY_TURNS = "turns"  #: alternating move / query steps (``QueryTurns``)
QUERY_AS_ACTION = "as_action"  #: one action space, the moves plus "query" (``QueryAsAction``)


@dataclass(frozen=True)
class MethodSpec:
    """One method of the comparison.

    Attributes:
        name: the ``method`` string (config key ``method``, factories' argument).
        query: :data:`QUERY_TURNS` or :data:`QUERY_AS_ACTION`.
        query_policy: with query turns, a learned query policy decides on query steps (action key
            ``query``); ``False``: every query step queries (the regular-query baseline).
        most_likely: the belief keeps only the most likely progression (the LTL2Action baseline) instead
            of the belief over possible LTLs (Eq. 2).
    """

    name: str
    query: str
    query_policy: bool
    most_likely: bool

    def actors(self, n_moves: int) -> dict[str, tuple[int | None, int]]:
        """``{action key: (phase, number of actions)}`` of the policies the method trains, the action
        policy first; phase ``None``: the actor decides at every step."""
        if self.query == QUERY_AS_ACTION:
            return {keys.ACTION: (None, n_moves + 1)}
        out = {keys.ACTION: (MOVE_PHASE, n_moves)}
        if self.query_policy:
            out[keys.QUERY] = (QUERY_PHASE, N_QUERY_DECISIONS)
        return out

    def query_transform(self, n_moves: int | None, noop_action: int | None, query_failure_prob: float,
                        seed: int | None):
        """The query transform of the method's stack (:class:`~laqbl_rl.transforms.QueryTurns` or
        :class:`~laqbl_rl.transforms.QueryAsAction`)."""
        from .transforms import QueryAsAction, QueryTurns

        if self.query == QUERY_AS_ACTION:
            return QueryAsAction(n_moves, noop_action, query_failure_prob, seed=seed)
        return QueryTurns(n_moves, noop_action, query_failure_prob, query_policy=self.query_policy, seed=seed)


METHOD_SPECS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec("ours", QUERY_TURNS, query_policy=True, most_likely=False),
        MethodSpec("ltl2action", QUERY_TURNS, query_policy=True, most_likely=True),
        MethodSpec("regular_query", QUERY_TURNS, query_policy=False, most_likely=False),
        MethodSpec("query_action", QUERY_AS_ACTION, query_policy=False, most_likely=False),
    )
}
METHODS = tuple(METHOD_SPECS)  #: the method names, in the paper's order


def method_spec(method: str | MethodSpec) -> MethodSpec:
    """The spec of ``method`` (a name of :data:`METHODS`, or a spec, returned as is); an unknown name
    raises ``ValueError``."""
    if isinstance(method, MethodSpec):
        return method
    if method not in METHOD_SPECS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    return METHOD_SPECS[method]
