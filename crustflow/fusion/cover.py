"""Percentage cover corrected for the classifier's errors, from its held-out confusion matrix (issue #16).

The classifier's cover is the share of cells it *calls* crust. With crust recall
(true-positive rate) ``tpr`` and the share of non-crust cells it calls crust
(false-positive rate) ``fpr``, the expected called share is
``q = tpr p + fpr (1 - p)`` for a true share ``p``; so

    p = (q - fpr) / (tpr - fpr)

(the misclassification correction of a proportion, Rogan & Gladen 1978). It
uses the rates *given the true class*, which do not depend on how much crust
the validation dive had, so a model validated on a crust-poor dive corrects a
crust-rich survey correctly (a precision-based correction would not). The
correction is linear in ``q``, so correcting the mean of the window series
equals the mean of the corrected windows.

The rates are known only from a finite number of held-out cells. Each true
class's row of the confusion matrix is given a Dirichlet posterior (counts
plus a Jeffreys prior of 1/2), and the corrected cover is drawn from it; the
interval is the percentile interval of those draws. Non-crust is the pooled
nodule and sediment rows, so the false-positive rate assumes the survey's mix
of nodules and sediment is that of the validation cells: a class without
validation cells is named in the result (``unvalidated_classes``).

The thesis's fixed cover error of 10 % (its ``cover_error_pct``) stays in the
linear and root-sum-square budgets; this is beside them.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CrustflowError

CLASS_NAMES = ("crust", "nodules", "sediment")
JEFFREYS = 0.5


def _check_confusion(confusion) -> np.ndarray:
    c = np.asarray(confusion, float)
    if c.shape != (3, 3) or not np.isfinite(c).all() or (c < 0).any():
        raise CrustflowError(f"confusion matrix: expected 3 x 3 non-negative counts (rows true crust, nodules, sediment; "
                             f"columns predicted), got shape {c.shape}")
    return c


def crust_rates(confusion) -> dict[str, float]:
    """Crust true-positive and false-positive rates of a 3 x 3 confusion matrix (rows true, columns predicted)."""
    c = _check_confusion(confusion)
    crust_n, other_n = c[0].sum(), c[1:].sum()
    tpr = c[0, 0] / crust_n if crust_n else float("nan")
    fpr = c[1:, 0].sum() / other_n if other_n else float("nan")
    return {"tpr": float(tpr), "fpr": float(fpr), "crust_cells": int(crust_n), "other_cells": int(other_n)}


def correct_cover(raw_pct, tpr, fpr):
    """The true cover for a called cover ``raw_pct`` (%), clipped to 0-100; NaN where ``tpr <= fpr``."""
    raw, tpr, fpr = (np.asarray(v, float) for v in (raw_pct, tpr, fpr))
    gap = tpr - fpr
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(gap > 0, (raw / 100.0 - fpr) / gap, np.nan)
    return np.clip(p, 0.0, 1.0) * 100.0


def rate_draws(confusion, draws: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``draws`` samples of (tpr, fpr) from Dirichlet posteriors of the crust row and of the pooled
    non-crust rows (each: counts of called crust / called non-crust, plus a Jeffreys prior)."""
    c = _check_confusion(confusion)
    crust = np.array([c[0, 0], c[0, 1:].sum()]) + JEFFREYS
    other = np.array([c[1:, 0].sum(), c[1:, 1:].sum()]) + JEFFREYS
    tpr = rng.dirichlet(crust, size=draws)[:, 0]
    fpr = rng.dirichlet(other, size=draws)[:, 0]
    return tpr, fpr


def corrected_cover(raw_pct: float, confusion, *, draws: int = 4000, level: float = 0.90,
                    seed: int = 0) -> dict[str, Any]:
    """The cover corrected for the classifier, its sd and ``level`` interval over the confusion counts.

    Returns ``raw_pct``, ``corrected_pct`` (from the observed rates), ``sd_pct``, ``interval_pct``
    ([low, high], percentiles of the draws), ``factor`` (corrected / raw, what the mass scales by),
    ``factor_draws`` (one per draw, for the tonnage bootstrap), the rates and cell counts, and
    ``unvalidated_classes`` (true classes without a validation cell). ``correctable`` is False when the
    classifier calls crust no more often on crust than elsewhere (then nothing can be corrected).
    """
    if not 0 < level < 1:
        raise CrustflowError(f"corrected_cover: level must be in (0, 1), got {level!r}")
    if not np.isfinite(raw_pct) or not 0 <= raw_pct <= 100:
        raise CrustflowError(f"corrected_cover: raw cover must be 0-100 %, got {raw_pct!r}")
    c = _check_confusion(confusion)
    rates = crust_rates(c)
    unvalidated = [name for name, row in zip(CLASS_NAMES, c) if row.sum() == 0]
    out: dict[str, Any] = {"raw_pct": float(raw_pct), **rates, "unvalidated_classes": unvalidated,
                           "level": level, "draws": int(draws), "prior": JEFFREYS}
    correctable = bool(rates["crust_cells"] and rates["other_cells"] and rates["tpr"] > rates["fpr"])
    out["correctable"] = correctable
    if not correctable:
        nan = float("nan")
        return {**out, "corrected_pct": nan, "sd_pct": nan, "interval_pct": [nan, nan], "factor": nan,
                "factor_draws": np.full(draws, np.nan)}
    tpr, fpr = rate_draws(c, draws, np.random.default_rng(seed))
    drawn = correct_cover(raw_pct, tpr, fpr)
    drawn = drawn[np.isfinite(drawn)]
    corrected = float(correct_cover(raw_pct, rates["tpr"], rates["fpr"]))
    tail = (1 - level) / 2 * 100
    with np.errstate(invalid="ignore", divide="ignore"):
        factor_draws = correct_cover(raw_pct, tpr, fpr) / raw_pct if raw_pct > 0 else np.ones(draws)
    return {**out, "corrected_pct": corrected, "sd_pct": float(np.std(drawn, ddof=1)),
            "interval_pct": [float(np.percentile(drawn, tail)), float(np.percentile(drawn, 100 - tail))],
            "factor": corrected / raw_pct if raw_pct > 0 else 1.0, "factor_draws": factor_draws}
