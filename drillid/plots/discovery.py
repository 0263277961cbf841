"""Figures of the open-world discovery (``drillid diagnose --discover --report DIR``).

Plain arrays in, PNG files out (:mod:`drillid.reports.discovery` assembles them):

* :func:`finding_figure`: the residual against the variable of a finding, binned (mean with
  two standard errors, counting correlated samples as one per correlation time), with the
  discovered form binned the same way: what the residual depends on, and how well the term
  found follows it;
* :func:`budget_figure`: the relative residual's spectrum against the noise model's (eta plus
  the white floor), the bands where it exceeds the model shaded;
* :func:`search_figure`: the variance every candidate explains out of sample, the null's 95 %
  quantile of the maximum, the findings highlighted.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drillid.errors import DataError  # noqa: E402
from drillid.plots import save_figure  # noqa: E402

logger = logging.getLogger(__name__)

__all__ = ["budget_figure", "finding_figure", "search_figure"]

#: Bins of the finding figure.
BINS = 24


def _binned(x: np.ndarray, y: np.ndarray, edges: np.ndarray, samples_per_independent: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    centres, means, errors = [], [], []
    index = np.digitize(x, edges[1:-1])
    for k in range(edges.size - 1):
        part = y[index == k]
        if part.size < 3:
            continue
        effective = max(1.0, part.size / max(samples_per_independent, 1.0))
        centres.append(0.5 * (edges[k] + edges[k + 1]))
        means.append(float(np.mean(part)))
        errors.append(float(np.std(part) / np.sqrt(effective)))
    return np.array(centres), np.array(means), np.array(errors)


def finding_figure(x: np.ndarray, residual: np.ndarray, prediction: np.ndarray | None,
                   path: str | Path, *, xlabel: str, title: str = "",
                   periodic: bool = False, samples_per_independent: float = 1.0) -> Path:
    """The residual against one variable, binned, with the discovered form binned alike.

    Parameters
    ----------
    x
        The finding's variable at the judged samples (an angle's phase in [0, 2 pi) when
        ``periodic``).
    residual
        Measured minus model torque [N m] at the same samples.
    prediction
        The discovered form at the same samples [N m], or None.
    samples_per_independent
        Samples per correlation time of the residual: the error bars count them as one.
    """
    x = np.asarray(x, dtype=float)
    residual = np.asarray(residual, dtype=float)
    good = np.isfinite(x) & np.isfinite(residual)
    if good.sum() < 10:
        raise DataError("fewer than 10 samples to draw the finding against")
    x, residual = x[good], residual[good]
    edges = (np.linspace(0.0, 2.0 * np.pi, BINS + 1) if periodic
             else np.unique(np.quantile(x, np.linspace(0.0, 1.0, BINS + 1))))
    figure, ax = plt.subplots(figsize=(8.5, 4.8))
    rng = np.random.default_rng(0)
    shown = rng.choice(x.size, size=min(x.size, 4000), replace=False)
    ax.plot(x[shown], residual[shown], ".", color="0.8", markersize=2, label="residual samples")
    centres, means, errors = _binned(x, residual, edges, samples_per_independent)
    ax.errorbar(centres, means, yerr=2 * errors, fmt="o", color="black", markersize=4,
                capsize=2, label="residual, binned mean +/- 2 standard errors")
    if prediction is not None:
        predicted = np.asarray(prediction, dtype=float)[good]
        centres_p, means_p, _ = _binned(x, predicted, edges, samples_per_independent)
        ax.plot(centres_p, means_p, "-", color="tab:red", linewidth=2,
                label="discovered form, binned alike")
    spread = np.nanpercentile(np.abs(residual), 99)
    ax.set_ylim(-1.3 * spread, 1.3 * spread)
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("measured - model torque [N m]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(figure, path)


def budget_figure(frequencies: np.ndarray, observed: np.ndarray, expected: np.ndarray,
                  bands: Sequence[Mapping[str, Any]], path: str | Path, *,
                  band_hz: tuple[float, float] | None = None, title: str = "") -> Path:
    """The relative residual's PSD against the noise model's, exceeding bands shaded."""
    frequencies = np.asarray(frequencies, dtype=float)
    keep = frequencies > 0
    figure, ax = plt.subplots(figsize=(8.5, 4.8))
    ax.loglog(frequencies[keep], np.asarray(observed)[keep], color="black", linewidth=1,
              label="residual / model torque (Welch)")
    ax.loglog(frequencies[keep], np.asarray(expected)[keep], color="tab:blue", linewidth=1.5,
              label="noise model: eta + white torque noise (mean of its surrogates)")
    labelled = False
    for band in bands:
        if band["exceeds"]:
            ax.axvspan(band["low_hz"], band["high_hz"], color="tab:red", alpha=0.15,
                       label=None if labelled else "exceeds the noise model")
            labelled = True
    if band_hz is not None:
        for edge in band_hz:
            ax.axvline(edge, color="0.5", linestyle=":", linewidth=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD of the relative residual [1/Hz]")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return save_figure(figure, path)


def search_figure(scores: Sequence[Mapping[str, Any]], null_quantile: float,
                  path: str | Path, *, level: float = 0.05, title: str = "") -> Path:
    """Variance explained out of sample by every candidate, the null's maximum quantile."""
    if not scores:
        raise DataError("no candidate was scored")
    labels = [f"{s['variable']} ({s['kind']})" for s in scores][::-1]
    values = np.array([s["variance_explained"] for s in scores])[::-1]
    found = np.array([s.get("finding", False) for s in scores])[::-1]
    figure, ax = plt.subplots(figsize=(8.5, 0.32 * len(labels) + 1.6))
    colours = np.where(found, "tab:red", "0.6")
    ax.barh(np.arange(len(labels)), np.clip(values, 0.0, None), color=colours)
    ax.axvline(null_quantile, color="black", linestyle="--", linewidth=1,
               label=f"null: {1 - level:.0%} quantile of the largest score")
    ax.set_yticks(np.arange(len(labels)), labels, fontsize=8)
    ax.set_xlabel("variance of the residual explained out of sample")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    return save_figure(figure, path)
