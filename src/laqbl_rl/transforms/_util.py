"""Small helpers shared by the transforms."""

from __future__ import annotations

import torch


def reset_mask(tensordict, batch: int, transform=None) -> torch.Tensor:
    """Which envs a ``_reset`` call resets (bool [B]): the parent env's reset entry (its ``reset_keys``,
    as TorchRL's ``InitTracker`` reads them; ``"_reset"`` for a transform on no env), any shape [B, ...],
    or all of them when there is none (a full reset)."""
    keys = ["_reset"]
    parent = None if transform is None else transform.parent
    if parent is not None:
        keys = list(parent.reset_keys) or keys
    r = None
    if tensordict is not None:
        for key in keys:
            r = tensordict.get(key, None)
            if r is not None:
                break
    if r is None:
        return torch.ones(batch, dtype=torch.bool)
    return r.reshape(batch, -1).any(-1).cpu()


#: the order of the transforms in a stack, which the errors of the checks below name
STACK_ORDER = ("LabelingFunction (or a base env that writes labels) -> EventDetector -> QueryTurns or "
               "QueryAsAction -> BeliefProgression")


def check_when_stacked(transform) -> None:
    """Run ``transform``'s checks of what it reads (``_check_observation_spec`` / ``_check_action_spec``)
    against the specs of the env below it, when it is put on an env (its ``set_container``): a wrong stack
    then fails when it is built, with an error that names the fix, rather than at its first step.

    TorchRL computes a TransformedEnv's specs lazily, so the spec methods alone would check only at the
    first use. Nothing is checked while the transform is on no env yet (in a ``Compose`` of its own) or if
    the env below cannot tell its specs yet (a lazily initialised transform before it): the spec methods
    run the same checks when TorchRL asks them."""
    try:
        parent = transform.parent
        if parent is None:
            return
        observation_spec, action_spec = parent.full_observation_spec, parent.full_action_spec
    except Exception:  # the spec methods check later
        return
    finally:
        transform.__dict__["_parent"] = None  # leave TorchRL's parent cache as it was: built on demand
    transform._check_observation_spec(observation_spec)
    transform._check_action_spec(action_spec)


def check_labels(observation_spec, who: str, n_props: int | None = None):
    """The ``labels`` spec (bool [..., P]) of the env below ``who``, or a ``ValueError`` that says what to do."""
    from .. import keys

    spec = observation_spec.get(keys.LABELS, None)
    if spec is None:
        raise ValueError(
            f"{who} reads {keys.LABELS!r} (bool [B, P], the true propositions), which the env below it does not "
            f"write: put a LabelingFunction (or an env that writes {keys.LABELS!r}) before it; the order is "
            f"{STACK_ORDER}"
        )
    if spec.dtype != torch.bool:
        raise ValueError(
            f"{who}: {keys.LABELS!r} must be bool [B, P] (True where a proposition holds), but the env below it "
            f"writes {spec.dtype}: make the labeling function write bool (LabelingFunction casts its table or "
            f"fn's result to bool)"
        )
    if n_props is not None and spec.shape[-1] != n_props:
        raise ValueError(
            f"{who} has {n_props} propositions, but {keys.LABELS!r} has {spec.shape[-1]} columns "
            f"(shape {tuple(spec.shape)}): give it the env's proposition names, one per column of {keys.LABELS!r}"
        )
    return spec


def check_not_yet(observation_spec, key: str, who: str, writer: str) -> None:
    """``ValueError`` if ``key``, which ``writer`` writes and which must come after ``who``, is already there."""
    if observation_spec.get(key, None) is not None:
        raise ValueError(
            f"{who} must come before {writer}, but the env below it already has {key!r} (written by {writer}): "
            f"stack them in the order {STACK_ORDER}"
        )
