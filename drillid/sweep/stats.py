"""Statistics of a sweep: per-speed summaries, Wilson intervals, the convergence function.

* Severity statistics use the realizations whose status is ``"ok"``; failed ones are counted
  (``n_failed``) and reported, never silently dropped nor counted as stable or unstable.
* ``p_exceed`` is the fraction of realizations with ``gamma > threshold``; its interval is the
  Wilson score interval (good coverage even at p near 0 or 1, where the normal one fails).
* The convergence function of Eq. (17), ``CV(ns) = (1/ns) sum_{i<=ns} int_B gamma_i(w)^2 dw``,
  integrates realization i over the Omega grid with the trapezoidal rule; a sample index enters
  only when its realization succeeded at every speed of the grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from drillid.errors import SweepError

__all__ = [
    "convergence_function",
    "crossing_speed",
    "gamma_matrix",
    "summarize",
    "wilson_interval",
]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95
                    ) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / trials``.

    Returns ``(nan, nan)`` when ``trials`` is 0.
    """
    if trials < 0 or successes < 0 or successes > trials:
        raise SweepError(f"need 0 <= successes <= trials, got {successes} of {trials}")
    if not 0 < confidence < 1:
        raise SweepError(f"confidence must lie in (0, 1), got {confidence}")
    if trials == 0:
        return math.nan, math.nan
    z = float(scipy_stats.norm.ppf(0.5 + 0.5 * confidence))
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    # Exact ends at 0 and 1 (the formula gives them up to round-off).
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def summarize(table: pd.DataFrame, omegas: Sequence[float], threshold: float = 0.5,
              confidence: float = 0.95, samples: int | None = None) -> pd.DataFrame:
    """One row per speed of ``omegas``: n, gamma mean/std/q05/q95, P(gamma > threshold).

    ``table`` holds the stored rows (columns ``omega_index, sample, status, gamma``);
    ``samples`` keeps only sample indices below it (a sweep rerun with fewer samples).
    """
    if not math.isfinite(threshold):
        raise SweepError(f"the severity threshold must be finite, got {threshold}")
    if samples is not None:
        table = table[table["sample"] < samples]
    rows = []
    for index, omega in enumerate(omegas):
        at = table[table["omega_index"] == index]
        ok = at[at["status"] == "ok"]
        gamma = ok["gamma"].to_numpy(dtype=float)
        n = int(gamma.size)
        exceed = int(np.count_nonzero(gamma > threshold))
        low, high = wilson_interval(exceed, n, confidence)
        rows.append({
            "omega": float(omega),
            "n": n,
            "n_failed": int(len(at) - n),
            "gamma_mean": float(gamma.mean()) if n else math.nan,
            "gamma_std": float(gamma.std(ddof=1)) if n > 1 else math.nan,
            "gamma_q05": float(np.quantile(gamma, 0.05)) if n else math.nan,
            "gamma_q95": float(np.quantile(gamma, 0.95)) if n else math.nan,
            "p_exceed": exceed / n if n else math.nan,
            "p_exceed_low": low,
            "p_exceed_high": high,
            "stick_fraction": float(np.mean(ok["n_stick"].to_numpy() > 0)) if n else math.nan,
        })
    return pd.DataFrame(rows)


def gamma_matrix(table: pd.DataFrame, n_omegas: int) -> np.ndarray:
    """Severity of sample i at speed k as an array (n_complete, n_omegas), sample order.

    Only samples whose realization succeeded at every speed are kept.
    """
    ok = table[table["status"] == "ok"]
    wide = ok.pivot_table(index="sample", columns="omega_index", values="gamma", aggfunc="first")
    wide = wide.reindex(columns=range(n_omegas))
    return wide.dropna().sort_index().to_numpy(dtype=float)


def convergence_function(gamma: np.ndarray, omegas: Sequence[float]) -> np.ndarray:
    """CV(ns) for ns = 1..n of Eq. (17): running mean of ``trapz(gamma_i**2, omegas)``.

    Parameters
    ----------
    gamma
        Severity of realization i at speed k, shape (n_samples, n_omegas).
    omegas
        The speed grid [rad/s] (the integration domain B).
    """
    gamma = np.asarray(gamma, dtype=float)
    omegas = np.asarray(omegas, dtype=float)
    if gamma.ndim != 2 or gamma.shape[1] != omegas.size:
        raise SweepError(f"gamma must have shape (n_samples, {omegas.size}), got {gamma.shape}")
    if omegas.size < 2:
        raise SweepError("the convergence function integrates over Omega: it needs >= 2 speeds")
    integrals = np.trapezoid(gamma**2, omegas, axis=1)
    return np.cumsum(integrals) / np.arange(1, integrals.size + 1)


def crossing_speed(omegas: Sequence[float], values: Sequence[float], level: float
                   ) -> tuple[float | None, str]:
    """Lowest speed above which ``values`` stay at or below ``level`` (linear interpolation).

    Returns ``(speed, note)``: ``speed`` is None when the curve exceeds ``level`` at the top
    of the grid (the crossing lies above the range) or never exceeds it (below the range); the
    note says which.
    """
    omegas = np.asarray(omegas, dtype=float)
    values = np.asarray(values, dtype=float)
    valid = np.isfinite(values)
    omegas, values = omegas[valid], values[valid]
    if omegas.size == 0:
        return None, "no finite values"
    above = np.flatnonzero(values > level)
    if above.size == 0:
        return None, f"never above {level:g} in [{omegas[0]:g}, {omegas[-1]:g}] rad/s"
    last = int(above[-1])
    if last == omegas.size - 1:
        return None, (f"still above {level:g} at {omegas[-1]:g} rad/s, the top of the range: "
                      "the crossing, if any, lies above it")
    w0, w1 = omegas[last], omegas[last + 1]
    v0, v1 = values[last], values[last + 1]
    speed = w0 + (v0 - level) / (v0 - v1) * (w1 - w0)
    return float(speed), "interpolated between grid speeds"
