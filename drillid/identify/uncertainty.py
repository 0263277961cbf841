"""Standard errors of least-squares fits whose residuals are autocorrelated.

A bit-rock law fitted to a torque record leaves residuals dominated by the fluctuation
``eta(t)`` of Eq. (13)-(15), which is correlated over seconds (its PSD is flat up to
``f0 ~ 0.3 Hz``): at 50 Hz, neighbouring residuals are nearly equal. The textbook formula
``sigma^2 (J'J)^-1`` assumes independent residuals and then understates the standard errors by
roughly the square root of the correlation length in samples (a factor of 5-15 here). This
module gives two honest alternatives.

HAC sandwich (:func:`hac_covariance`)
    Newey-West (1987): ``Cov = H^-1 Omega H^-1`` with ``H = J'WJ`` and ``Omega`` the long-run
    covariance of the scores ``g_i = w_i J_i r_i``, estimated with the Bartlett kernel,
    ``Omega = sum_{|l| <= L} (1 - |l| / (L + 1)) Gamma_l``. Samples excluded from the fit (stick
    phases) keep their place on the time grid with a zero score, so lags are counted in time,
    not in used samples. Bandwidth rule (:func:`andrews_bandwidth`): Andrews (1991) plug-in for
    the Bartlett kernel with an AR(1) approximation of each score column,
    ``L = 1.1447 (alpha n)^(1/3)``, ``alpha = sum 4 rho^2 s^4 / ((1-rho)^6 (1+rho)^2) /
    sum s^4 / (1-rho)^4``, floored at twice the integrated autocorrelation time of the
    residuals so that a kernel narrower than the correlation it must capture is never used.

Block bootstrap (:func:`block_bootstrap_weights`, :func:`bootstrap_covariance`)
    Circular block bootstrap (Politis and Romano 1992) on the time grid: blocks of ``block``
    consecutive samples are drawn with uniformly random starts (wrapping around) until the
    record length is reached; each grid sample gets a weight equal to the number of times it
    was drawn, and the fit is repeated with these weights. For a given length the bootstrap
    variance matches the Bartlett-kernel HAC estimate with ``L = block`` (Kunsch 1989), so the
    same bandwidth rule supplies the default block length.

Both assume the model is adequate (the residual is noise, not missing physics) and that the
record holds many correlation lengths; with only a few, every estimate is itself uncertain and
the fit warns about it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drillid.errors import FitError

logger = logging.getLogger(__name__)

__all__ = [
    "CovarianceEstimate",
    "andrews_bandwidth",
    "block_bootstrap_weights",
    "bootstrap_covariance",
    "correlation_from_covariance",
    "hac_covariance",
    "integrated_autocorrelation_time",
    "naive_covariance",
]


@dataclass(frozen=True)
class CovarianceEstimate:
    """A parameter covariance with how it was made.

    Attributes
    ----------
    covariance
        ``(k, k)`` covariance of the fitted parameters (the columns of the Jacobian).
    method
        ``"hac"``, ``"block_bootstrap"`` or ``"iid"``.
    bandwidth
        Bartlett bandwidth or bootstrap block length [samples of the time grid].
    n_effective
        Rough number of independent samples, ``n / (2 tau)`` with ``tau`` the integrated
        autocorrelation time of the residuals.
    details
        Method-specific extras (bootstrap replicates, failures, the iid covariance).
    """

    covariance: NDArray[np.float64]
    method: str
    bandwidth: int
    n_effective: float
    details: dict

    @property
    def std_errors(self) -> NDArray[np.float64]:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))


def _on_grid(values: NDArray[np.float64], positions: NDArray[np.int64] | None,
             n_grid: int | None) -> NDArray[np.float64]:
    """Place rows of ``values`` at their time-grid positions, zeros elsewhere."""
    if positions is None:
        return values
    positions = np.asarray(positions, dtype=np.int64)
    if positions.shape[0] != values.shape[0]:
        raise FitError(
            f"{positions.shape[0]} grid positions for {values.shape[0]} residuals; give one "
            "position per fitted sample"
        )
    if np.any(np.diff(positions) <= 0):
        raise FitError("grid positions must be strictly increasing (samples in time order)")
    size = int(positions[-1]) + 1 if n_grid is None else int(n_grid)
    if positions[0] < 0 or positions[-1] >= size:
        raise FitError(f"grid positions must lie in [0, {size})")
    grid = np.zeros((size,) + values.shape[1:])
    grid[positions] = values
    return grid


def _autocovariances(grid: NDArray[np.float64], max_lag: int) -> NDArray[np.float64]:
    """``Gamma_l = sum_i g_i g_{i+l}'`` for l = 0..max_lag, shape (max_lag + 1, k, k).

    Computed for all column pairs with FFTs (zero padded, so no wrap-around): a loop over lags
    would cost ``L n k^2`` and take seconds for 30 000 samples and hundreds of lags.
    """
    n, k = grid.shape
    size = int(2 ** math.ceil(math.log2(max(2 * n, 2))))
    spectrum = np.fft.rfft(grid, n=size, axis=0)
    gammas = np.empty((max_lag + 1, k, k))
    for a in range(k):
        cross = np.fft.irfft(np.conj(spectrum[:, a : a + 1]) * spectrum, n=size, axis=0)
        gammas[:, a, :] = cross[: max_lag + 1]
    return gammas


def integrated_autocorrelation_time(
    residuals: ArrayLike,
    positions: ArrayLike | None = None,
    n_grid: int | None = None,
    max_lag: int | None = None,
) -> float:
    """Integrated autocorrelation time ``tau = 1/2 + sum_l rho_l`` [grid samples].

    The sum is cut at the first lag where the autocorrelation drops below zero (the initial
    positive sequence of Geyer 1992), which keeps the noisy tail from dominating. With
    excluded samples on the grid, ``rho_l`` is the correlation over the pairs that both exist.
    """
    values = np.asarray(residuals, dtype=float).reshape(-1, 1)
    values = values - values.mean()
    grid = _on_grid(values, None if positions is None else np.asarray(positions), n_grid)
    present = _on_grid(np.ones_like(values), None if positions is None else
                       np.asarray(positions), n_grid)
    n = grid.shape[0]
    max_lag = min(n - 1, max_lag if max_lag is not None else max(10, n // 4))
    gammas = _autocovariances(grid, max_lag)[:, 0, 0]
    pairs = _autocovariances(present, max_lag)[:, 0, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (gammas / np.maximum(pairs, 1.0)) / (gammas[0] / max(pairs[0], 1.0))
    tau = 0.5
    for lag in range(1, max_lag + 1):
        if not np.isfinite(rho[lag]) or rho[lag] <= 0.0 or pairs[lag] < 0.1 * pairs[0]:
            break
        tau += float(rho[lag])
    return tau


def andrews_bandwidth(scores: ArrayLike, positions: ArrayLike | None = None,
                      n_grid: int | None = None) -> int:
    """Andrews (1991) AR(1) plug-in bandwidth for the Bartlett kernel [grid samples].

    Each score column is approximated by an AR(1) process with lag-one correlation ``rho_a``
    and innovation variance ``s_a^2`` (estimated on pairs of neighbouring fitted samples);
    ``alpha = sum 4 rho^2 s^4 / ((1 - rho)^6 (1 + rho)^2) / sum s^4 / (1 - rho)^4`` and
    ``L = 1.1447 (alpha n)^(1/3)``. ``rho`` is capped at 0.995: beyond it the AR(1) formula
    diverges while the record cannot resolve the difference.
    """
    values = np.asarray(scores, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    n_rows = values.shape[0]
    if positions is None:
        neighbour = np.ones(n_rows - 1, dtype=bool)
        size = n_rows
    else:
        positions = np.asarray(positions, dtype=np.int64)
        neighbour = np.diff(positions) == 1
        size = int(n_grid) if n_grid is not None else int(positions[-1]) + 1
    if neighbour.sum() < 3:
        return 1
    numerator = denominator = 0.0
    for column in values.T:
        x, y = column[:-1][neighbour], column[1:][neighbour]
        scale = float(np.dot(x, x))
        if scale <= 0.0:
            continue
        rho = float(np.clip(np.dot(x, y) / scale, -0.995, 0.995))
        s2 = float(np.mean((y - rho * x) ** 2))
        numerator += 4.0 * rho**2 * s2**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        denominator += s2**2 / (1.0 - rho) ** 4
    if denominator <= 0.0:
        return 1
    alpha = numerator / denominator
    return max(1, int(math.ceil(1.1447 * (alpha * size) ** (1.0 / 3.0))))


def _bandwidth(residuals, scores, positions, n_grid, bandwidth) -> tuple[int, float]:
    tau = integrated_autocorrelation_time(residuals, positions, n_grid)
    if bandwidth is None:
        rule = andrews_bandwidth(scores, positions, n_grid)
        # A Bartlett window shorter than the correlation it must sum under-counts it.
        bandwidth = max(rule, int(math.ceil(2.0 * tau)))
    bandwidth = int(bandwidth)
    if bandwidth < 0:
        raise FitError(f"bandwidth must be >= 0 samples, got {bandwidth}")
    return bandwidth, tau


def naive_covariance(jacobian: ArrayLike, residuals: ArrayLike,
                     weights: ArrayLike | None = None) -> NDArray[np.float64]:
    """The iid formula ``s^2 (J'WJ)^-1`` (for comparison only: wrong for correlated data)."""
    J = np.asarray(jacobian, dtype=float)  # noqa: N806 - the usual symbol
    r = np.asarray(residuals, dtype=float)
    w = np.ones_like(r) if weights is None else np.asarray(weights, dtype=float)
    k = J.shape[1]
    dof = max(float(w.sum()) - k, 1.0)
    s2 = float(np.sum(w * r**2)) / dof
    return s2 * _inverse(J.T @ (w[:, None] * J))


def _inverse(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    try:
        return np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        logger.warning("singular curvature matrix; using the pseudo-inverse")
        return np.linalg.pinv(matrix)


def hac_covariance(
    jacobian: ArrayLike,
    residuals: ArrayLike,
    positions: ArrayLike | None = None,
    *,
    n_grid: int | None = None,
    weights: ArrayLike | None = None,
    bandwidth: int | None = None,
) -> CovarianceEstimate:
    """Newey-West sandwich covariance of a (weighted) least-squares estimate.

    Parameters
    ----------
    jacobian
        ``(n, k)`` derivative of the model prediction (or of the residual: the sign cancels)
        with respect to the ``k`` fitted parameters, at the estimate.
    residuals
        ``(n,)`` residuals at the estimate.
    positions
        Position of each fitted sample on the uniform time grid (increasing integers); None
        means the samples are consecutive.
    n_grid
        Length of the time grid (default: last position + 1).
    weights
        Least-squares weights (default 1).
    bandwidth
        Bartlett bandwidth in grid samples; None for the rule in the module docstring.

    Returns
    -------
    CovarianceEstimate
    """
    J = np.asarray(jacobian, dtype=float)  # noqa: N806
    r = np.asarray(residuals, dtype=float)
    if J.ndim != 2 or r.shape != (J.shape[0],):
        raise FitError(f"jacobian {J.shape} and residuals {r.shape} do not match")
    w = np.ones_like(r) if weights is None else np.asarray(weights, dtype=float)
    n, k = J.shape
    if n <= k:
        raise FitError(f"{n} samples cannot determine {k} parameters")
    scores = (w * r)[:, None] * J
    pos = None if positions is None else np.asarray(positions, dtype=np.int64)
    bandwidth, tau = _bandwidth(r, scores, pos, n_grid, bandwidth)
    grid = _on_grid(scores, pos, n_grid)
    lag_count = min(bandwidth, grid.shape[0] - 1)
    gammas = _autocovariances(grid, lag_count)
    omega = gammas[0].copy()
    for lag in range(1, lag_count + 1):
        kernel = 1.0 - lag / (bandwidth + 1.0)
        omega += kernel * (gammas[lag] + gammas[lag].T)
    omega *= n / (n - k)  # small-sample correction, as in the iid formula
    bread = _inverse(J.T @ (w[:, None] * J))
    covariance = bread @ omega @ bread
    covariance = 0.5 * (covariance + covariance.T)
    span = grid.shape[0]
    return CovarianceEstimate(
        covariance=covariance,
        method="hac",
        bandwidth=bandwidth,
        n_effective=n / max(2.0 * tau, 1.0),
        details={"tau_samples": tau, "grid_samples": span,
                 "iid_covariance": naive_covariance(J, r, w)},
    )


def block_bootstrap_weights(
    n_grid: int,
    block: int,
    n_replicates: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Circular block bootstrap counts: ``(n_replicates, n_grid)`` draws per grid sample.

    Each replicate strings together ``ceil(n_grid / block)`` blocks with uniform random starts
    on the circle (the record wraps around, so the ends are not under-sampled), truncated to
    ``n_grid`` samples.
    """
    if block < 1:
        raise FitError(f"block length must be at least one sample, got {block}")
    block = min(int(block), int(n_grid))
    n_blocks = int(math.ceil(n_grid / block))
    counts = np.zeros((n_replicates, n_grid))
    offsets = np.arange(block)
    for replicate in range(n_replicates):
        starts = rng.integers(0, n_grid, size=n_blocks)
        drawn = ((starts[:, None] + offsets[None, :]) % n_grid).ravel()[:n_grid]
        counts[replicate] = np.bincount(drawn, minlength=n_grid)
    return counts


def bootstrap_covariance(
    refit: Callable[[NDArray[np.float64]], NDArray[np.float64] | None],
    residuals: ArrayLike,
    positions: ArrayLike,
    n_grid: int,
    *,
    n_replicates: int = 200,
    block: int | None = None,
    scores: ArrayLike | None = None,
    seed: int = 0,
    progress: bool = False,
) -> CovarianceEstimate:
    """Covariance from a circular block bootstrap of the time grid.

    Parameters
    ----------
    refit
        ``refit(weights)`` returns the parameter vector fitted with per-sample weights
        (``weights`` has one entry per fitted sample), or None when that replicate failed.
    residuals, positions, n_grid
        Residuals at the estimate and their grid positions (for the default block length).
    n_replicates
        Number of bootstrap replicates.
    block
        Block length [grid samples]; None for the HAC bandwidth rule on ``scores``.
    seed
        Seed of the resampling (deterministic).
    progress
        Show a tqdm progress bar.
    """
    r = np.asarray(residuals, dtype=float)
    pos = np.asarray(positions, dtype=np.int64)
    score_values = r[:, None] if scores is None else np.asarray(scores, dtype=float)
    default_block, tau = _bandwidth(r, score_values, pos, n_grid, block)
    block = max(1, default_block)
    rng = np.random.default_rng(seed)
    counts = block_bootstrap_weights(n_grid, block, n_replicates, rng)
    iterator = range(n_replicates)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="block bootstrap", unit="fit")
    replicates, failures = [], 0
    for replicate in iterator:
        weights = counts[replicate, pos]
        estimate = refit(weights)
        if estimate is None:
            failures += 1
            continue
        replicates.append(np.asarray(estimate, dtype=float))
    if len(replicates) < max(10, n_replicates // 2):
        raise FitError(
            f"the block bootstrap failed in {failures} of {n_replicates} replicates; use "
            "uncertainty='hac', fix poorly determined parameters, or give a longer record"
        )
    samples = np.vstack(replicates)
    covariance = np.cov(samples, rowvar=False, ddof=1)
    covariance = np.atleast_2d(covariance)
    return CovarianceEstimate(
        covariance=covariance,
        method="block_bootstrap",
        bandwidth=block,
        n_effective=r.size / max(2.0 * tau, 1.0),
        details={"tau_samples": tau, "replicates": samples, "failures": failures},
    )


def correlation_from_covariance(covariance: ArrayLike) -> NDArray[np.float64]:
    """Correlation matrix (zero where a variance is zero)."""
    cov = np.asarray(covariance, dtype=float)
    scale = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov / np.outer(scale, scale)
    correlation[~np.isfinite(correlation)] = 0.0
    np.fill_diagonal(correlation, 1.0)
    return correlation
