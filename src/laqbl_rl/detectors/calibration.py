"""Accuracy and calibration of a classifier's softmax (plain torch).

Inputs: ``probs`` float [n, C] (rows sum to 1), ``labels`` int64 [n]. The confidence of a prediction
is its largest probability, and it is correct when that class is the label.

=====================================  =================================================================
:func:`reliability_bins`               per equal-width confidence bin over [0, 1] (15 by default): count,
                                       mean confidence, accuracy (NaN where empty)
:func:`expected_calibration_error`     ECE = sum over bins of (count / n) * |accuracy - confidence|
                                       (Guo et al. 2017, 15 bins)
:func:`fit_temperature`                the T > 0 that minimises the NLL of ``softmax(logits / T)`` (on
                                       the validation split: temperature scaling)
:func:`summary`                        accuracy, ECE, NLL, Brier score, mean confidence, n
=====================================  =================================================================
"""

from __future__ import annotations

import math

import torch

__all__ = ["expected_calibration_error", "fit_temperature", "reliability_bins", "summary"]


def _check(probs: torch.Tensor, labels: torch.Tensor) -> None:
    if probs.ndim != 2 or labels.shape != probs.shape[:1]:
        raise ValueError(f"probs must be [n, C] and labels [n], got {tuple(probs.shape)} and {tuple(labels.shape)}")


def reliability_bins(probs: torch.Tensor, labels: torch.Tensor, n_bins: int = 15) -> dict:
    """``{"edges": [n_bins+1], "count": [n_bins], "confidence": [n_bins], "accuracy": [n_bins]}`` (lists)."""
    _check(probs, labels)
    conf, pred = probs.max(-1)
    correct = (pred == labels).double()
    conf = conf.double()
    edges = torch.linspace(0.0, 1.0, n_bins + 1, dtype=torch.float64)
    # bin b holds conf in (edges[b], edges[b+1]]; a confidence of exactly 0 goes to the first bin
    idx = (torch.bucketize(conf, edges, right=False) - 1).clamp(0, n_bins - 1)
    count = torch.bincount(idx, minlength=n_bins).double()
    conf_sum = torch.bincount(idx, weights=conf, minlength=n_bins)
    acc_sum = torch.bincount(idx, weights=correct, minlength=n_bins)
    nan = torch.full((n_bins,), math.nan, dtype=torch.float64)
    return {"edges": edges.tolist(), "count": count.long().tolist(),
            "confidence": torch.where(count > 0, conf_sum / count.clamp(min=1), nan).tolist(),
            "accuracy": torch.where(count > 0, acc_sum / count.clamp(min=1), nan).tolist()}


def expected_calibration_error(probs: torch.Tensor, labels: torch.Tensor, n_bins: int = 15) -> float:
    bins = reliability_bins(probs, labels, n_bins)
    n = max(1, sum(bins["count"]))
    return float(sum(c / n * abs(a - f) for c, a, f in zip(bins["count"], bins["accuracy"], bins["confidence"]) if c))


def fit_temperature(logits: torch.Tensor, labels: torch.Tensor, steps: int = 200) -> float:
    """Temperature scaling: argmin over T > 0 of the mean NLL of ``softmax(logits / T)`` (LBFGS on log T)."""
    _check(logits, labels)
    logits = logits.detach().double()
    log_t = torch.zeros((), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([log_t], lr=0.1, max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(logits / log_t.exp(), labels)
        loss.backward()
        return loss

    opt.step(closure)
    return float(log_t.detach().exp().clamp(1e-2, 1e2))


def summary(probs: torch.Tensor, labels: torch.Tensor, n_bins: int = 15) -> dict:
    _check(probs, labels)
    p = probs.double().clamp(1e-12, 1.0)
    onehot = torch.nn.functional.one_hot(labels, probs.shape[-1]).double()
    return {"n": int(labels.numel()),
            "accuracy": float((probs.argmax(-1) == labels).double().mean()),
            "ece": expected_calibration_error(probs, labels, n_bins),
            "nll": float(-p.gather(1, labels.view(-1, 1)).log().mean()),
            "brier": float(((probs.double() - onehot) ** 2).sum(-1).mean()),
            "mean_confidence": float(probs.max(-1).values.double().mean())}
