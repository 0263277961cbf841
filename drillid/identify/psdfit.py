"""Identification of the PSD of the torque fluctuation ``eta`` (Eq. 14, Eq. 15, Fig. 6).

Workflow: ``eta = T_measured / T_law - 1`` (:func:`eta_from_torque`), a Welch estimate of its
one-sided PSD (:func:`welch_psd`), then a least-squares fit of Eq. (15) in log-log space with
Ipopt through CasADi (:class:`PSDFit`).

Fit formulation
---------------
The break frequency ``f0`` enters Eq. (15) only through an indicator, so the least-squares
objective is piecewise constant in ``f0`` (zero gradient, jumps when ``f0`` crosses a bin) and
a gradient-based solver cannot move it. We therefore fit ``(A0, a, b)`` with the break defined
by continuity, ``f0 = exp((A0 - b) / a)``; for ``a < 0`` the model is then
``log S = min(A0, a log f + b)``. The kink of ``min`` is replaced by a smooth minimum whose
sharpness is raised over a short continuation (warm started), so that the final model differs
from the exact ``min`` by less than ``log(2) / sharpness`` (7e-4 in log S). The paper's printed
values are continuous to 0.03 in log S, well inside the scatter of a Welch estimate, so this
costs nothing in fidelity. ``f0`` is kept within its parameter bounds by a constraint.

Weighting: Welch bins are uniform in ``f``, so a plain sum over bins would be dominated by the
many high-frequency bins. Each bin is weighted by its width in ``log f`` (``~ df / f``), which
makes the objective a quadrature over ``log f``: every decade counts the same.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi
import numpy as np
import scipy.signal
import scipy.special
from numpy.typing import ArrayLike, NDArray

from drillid.errors import DataError, FitError
from drillid.model.psd import PaperPSD

logger = logging.getLogger(__name__)

__all__ = ["PSDFit", "WelchEstimate", "eta_from_torque", "welch_psd"]

#: Names of the fitted parameters (f0 follows from continuity).
FITTED = ("A0", "a", "b")

_MIN_SAMPLES = 256
_MIN_SEGMENTS = 4
_MIN_BINS = 10


def _finite_1d(values: ArrayLike, label: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DataError(f"{label} must be numeric") from error
    if array.ndim != 1:
        raise DataError(f"{label} must be one-dimensional, got shape {array.shape}")
    bad = ~np.isfinite(array)
    if np.any(bad):
        raise DataError(
            f"{label} has {int(bad.sum())} NaN/infinite value(s) (first at index "
            f"{int(np.argmax(bad))}); remove or interpolate them first"
        )
    return array


def eta_from_torque(
    torque_measured: ArrayLike,
    torque_law: ArrayLike,
    *,
    relative_threshold: float = 1e-3,
) -> NDArray[np.float64]:
    """Experimental fluctuation ``eta = T_measured / T_law - 1`` (Eq. 14).

    Parameters
    ----------
    torque_measured
        Measured bit torque, 1-D.
    torque_law
        Deterministic bit-rock law evaluated on the measured bit speed and acceleration, same
        shape and unit.
    relative_threshold
        ``|T_law|`` below ``relative_threshold * max|T_law|`` is treated as zero: the ratio
        would amplify measurement noise without bound there.

    Raises
    ------
    DataError
        Shapes differ, values are not finite, or ``T_law`` is (near) zero somewhere. The law
        vanishes in stick phases (bit speed 0); cut such phases out before calling.
    """
    measured = _finite_1d(torque_measured, "torque_measured")
    law = _finite_1d(torque_law, "torque_law")
    if measured.shape != law.shape:
        raise DataError(
            f"torque_measured has shape {measured.shape} but torque_law has {law.shape}; "
            "evaluate the law on the same samples"
        )
    if measured.size == 0:
        raise DataError("torque series are empty")
    scale = float(np.max(np.abs(law)))
    small = np.abs(law) <= relative_threshold * scale
    if scale == 0.0 or np.any(small):
        raise DataError(
            f"torque_law is near zero at {int(small.sum())} of {law.size} samples (first at "
            f"index {int(np.argmax(small))}, |T_law| <= {relative_threshold:g} * max|T_law|): "
            "eta = T/T_law - 1 is undefined there; remove stick phases (bit speed ~ 0) "
            "before computing eta"
        )
    return measured / law - 1.0


@dataclass(frozen=True)
class WelchEstimate:
    """A Welch PSD estimate with what is needed to judge its statistics.

    Unpacks as ``frequencies, psd = welch_psd(...)``.

    Attributes
    ----------
    frequencies
        Frequencies [Hz] from 0 to Nyquist.
    psd
        One-sided PSD [1/Hz] (``sum(psd) * df`` is the variance of the detrended series).
    segment_length
        Samples per segment.
    n_segments
        Number of (overlapping) segments averaged.
    dof
        Equivalent degrees of freedom ``nu`` of each bin (``nu psd / S ~ chi2(nu)``), from
        Welch's formula with the window overlap correlation.
    bin_correlation
        Correlation of the power in bins ``0, 1, 2, 3`` apart for a white input (window
        leakage); the fit uses it as an approximation of the correlation of
        log-PSD errors for its standard errors (twin experiments: within ~15 %).
    """

    frequencies: NDArray[np.float64]
    psd: NDArray[np.float64]
    segment_length: int
    n_segments: int
    dof: float
    bin_correlation: tuple[float, ...] = field(default=(1.0,))

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        yield self.frequencies
        yield self.psd


def _window_statistics(
    window: NDArray[np.float64], step: int, n_segments: int
) -> tuple[float, tuple[float, ...]]:
    """Equivalent dof of a Welch average and the power correlation of neighbouring bins."""
    length = window.size
    energy = float(np.sum(window**2))
    # Welch (1967): nu = 2K / (1 + 2 sum_j (1 - j/K) rho_j^2), rho_j the window overlap at
    # shift j*step.
    correction = 0.0
    for shift_index in range(1, n_segments):
        shift = shift_index * step
        if shift >= length:
            break
        rho = float(np.sum(window[: length - shift] * window[shift:])) / energy
        correction += (1.0 - shift_index / n_segments) * rho**2
    dof = 2.0 * n_segments / (1.0 + 2.0 * correction)
    # Power correlation of bins m apart for white input: |sum w^2 e^{2 pi i m n/L}|^2 / E^2.
    n = np.arange(length)
    correlation = tuple(
        float(abs(np.sum(window**2 * np.exp(2j * np.pi * m * n / length))) ** 2 / energy**2)
        for m in range(4)
    )
    return dof, correlation


def welch_psd(
    eta: ArrayLike,
    sample_rate_hz: float,
    *,
    segment_seconds: float | None = None,
    overlap: float = 0.5,
    window: str = "hann",
    detrend: str = "constant",
) -> WelchEstimate:
    """One-sided Welch PSD [1/Hz] of ``eta`` (scipy.signal.welch, ``scaling="density"``).

    Parameters
    ----------
    eta
        Uniformly sampled series, 1-D.
    sample_rate_hz
        Sampling rate [Hz].
    segment_seconds
        Segment length [s]. Default: the largest power-of-two number of samples not exceeding
        ``N / 8``. That leaves about 15 half-overlapping segments (log-PSD scatter ~0.25 per
        bin), while the frequency step ``fs / nperseg`` stays fine enough to put tens of bins
        below a break frequency of a few tenths of a Hz in a record of an hour or so.
    overlap
        Fraction of segment overlap, in ``[0, 1)``.
    window, detrend
        Passed to :func:`scipy.signal.welch`.
    """
    series = _finite_1d(eta, "eta")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise DataError(f"sample_rate_hz must be finite and positive, got {sample_rate_hz}")
    if not 0.0 <= overlap < 1.0:
        raise DataError(f"overlap must lie in [0, 1), got {overlap}")
    if series.size < _MIN_SAMPLES:
        raise DataError(
            f"eta has {series.size} samples; a PSD estimate needs at least {_MIN_SAMPLES} "
            "(record a longer series)"
        )
    if segment_seconds is None:
        segment_length = 2 ** int(math.floor(math.log2(series.size / 8)))
    else:
        segment_length = int(round(segment_seconds * sample_rate_hz))
    step = segment_length - int(round(overlap * segment_length))
    if segment_length < 16 or step < 1:
        raise DataError(f"segment of {segment_length} samples is too short; lengthen it")
    n_segments = 1 + (series.size - segment_length) // step if series.size >= segment_length else 0
    if n_segments < _MIN_SEGMENTS:
        raise DataError(
            f"eta has {series.size} samples: only {n_segments} segment(s) of {segment_length}; "
            f"need >= {_MIN_SEGMENTS} for a usable Welch average (shorten segment_seconds or "
            "use a longer record)"
        )
    frequencies, psd = scipy.signal.welch(
        series,
        fs=sample_rate_hz,
        window=window,
        nperseg=segment_length,
        noverlap=segment_length - step,
        detrend=detrend,
        scaling="density",
        return_onesided=True,
    )
    window_values = scipy.signal.get_window(window, segment_length)
    dof, correlation = _window_statistics(window_values, step, n_segments)
    return WelchEstimate(frequencies, psd, segment_length, n_segments, dof, correlation)


class PSDFit:
    """Fit of the PSD model of Eq. (15) to a measured PSD, in log-log space, with Ipopt.

    Parameters
    ----------
    f_max
        Upper end [Hz] of the fitted band (the paper's Fig. 6 goes to a few Hz).
    f_min
        Lower end [Hz]; default the lowest non-zero frequency given (in :meth:`fit_series`,
        the second lowest, because detrending depletes the first Welch bin).
    initial
        Starting values ``{"A0", "a", "b"}``; default :meth:`guess` on the data.
    sharpness
        Continuation of the smooth-minimum sharpness (1 / width in log S units).
    bias_correction
        Remove the mean of ``log(chi2_nu / nu)`` (``psi(nu/2) - log(nu/2)``) from the log
        PSD when the degrees of freedom are known, so ``A0`` and ``b`` are not biased low.
    segment_seconds
        Welch segment length used by :meth:`fit_series` (see :func:`welch_psd`).
    max_iter, tol
        Ipopt settings.

    Attributes
    ----------
    params_ : dict
        ``f0, A0, a, b`` (``f0 = exp((A0 - b) / a)``).
    std_errors_ : dict
        Asymptotic standard errors (sandwich estimate, residual scatter, neighbouring-bin
        correlation from the window; ``f0`` by the delta method).
    model_ : PaperPSD
        Fitted model (``scale = 1``).
    r2_loglog_, rmse_loglog_ : float
        Weighted R^2 and RMS residual of ``log S`` over the band.
    ipopt_status_ : str
        Ipopt return status of the last continuation stage.
    initial_ : dict
        Starting values used.
    frequencies_, psd_, model_psd_, weights_ : ndarray
        Band frequencies, measured PSD (bias corrected if applicable), model PSD, weights.
    frequencies_all_, psd_all_ : ndarray
        Everything given (for plots outside the band).
    welch_ : WelchEstimate or None
        The estimate made by :meth:`fit_series`.
    """

    def __init__(
        self,
        f_max: float = 5.0,
        f_min: float | None = None,
        *,
        initial: Mapping[str, float] | None = None,
        sharpness: Sequence[float] = (3.0, 10.0, 30.0, 100.0, 1000.0),
        bias_correction: bool = True,
        segment_seconds: float | None = None,
        max_iter: int = 500,
        tol: float = 1e-10,
    ) -> None:
        self.f_max = f_max
        self.f_min = f_min
        self.initial = initial
        self.sharpness = sharpness
        self.bias_correction = bias_correction
        self.segment_seconds = segment_seconds
        self.max_iter = max_iter
        self.tol = tol

    # -- data preparation -----------------------------------------------------------------
    def _band(
        self, frequencies: ArrayLike, psd: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        f = _finite_1d(frequencies, "frequencies")
        s = _finite_1d(psd, "psd")
        if f.shape != s.shape:
            raise DataError(f"frequencies {f.shape} and psd {s.shape} differ in shape")
        if not (math.isfinite(self.f_max) and self.f_max > 0.0):
            raise DataError(f"f_max must be a positive frequency in Hz, got {self.f_max}")
        f_min = self.f_min if self.f_min is not None else 0.0
        keep = (f > 0.0) & (f >= f_min) & (f <= self.f_max)
        order = np.argsort(f[keep])
        f_band, s_band = f[keep][order], s[keep][order]
        if f_band.size < _MIN_BINS:
            raise DataError(
                f"only {f_band.size} PSD bins in the band [{f_min:g}, {self.f_max:g}] Hz; need "
                f">= {_MIN_BINS}: widen the band or use longer Welch segments"
            )
        if np.any(s_band <= 0.0):
            raise DataError(
                f"the PSD is zero or negative at {int(np.sum(s_band <= 0.0))} bins in the band "
                "(a constant or quantized eta?); a log-log fit needs a strictly positive PSD"
            )
        if np.ptp(np.log(s_band)) < 1e-9:
            raise DataError("the PSD is constant over the band: nothing to fit a break to")
        return f_band, s_band

    @staticmethod
    def _log_weights(frequencies: NDArray[np.float64]) -> NDArray[np.float64]:
        # Width of each bin in log f (central differences): a quadrature rule over log f.
        widths = np.gradient(np.log(frequencies))
        return widths / widths.sum()

    def guess(self, frequencies: ArrayLike, psd: ArrayLike) -> dict[str, float]:
        """Starting values from a profile search over the break frequency.

        For each candidate break on a log grid inside the band, ``A0`` is the weighted mean
        of ``log S`` below it and ``(a, b)`` the weighted regression line above it; the
        candidate with the smallest weighted residual wins. Values are clipped to the bounds.
        """
        f, s = self._band(frequencies, psd)
        x, y = np.log(f), np.log(s)
        weights = self._log_weights(f)
        best: tuple[float, float, float, float] | None = None
        for log_break in np.linspace(x[0], x[-1], 42)[1:-1]:
            below, above = x < log_break, x >= log_break
            if below.sum() < 3 or above.sum() < 3:
                continue
            level = float(np.average(y[below], weights=weights[below]))
            slope, intercept = np.polyfit(x[above], y[above], 1, w=np.sqrt(weights[above]))
            residual = float(
                np.sum(weights[below] * (y[below] - level) ** 2)
                + np.sum(weights[above] * (y[above] - slope * x[above] - intercept) ** 2)
            )
            if best is None or residual < best[0]:
                best = (residual, level, float(slope), float(intercept))
        if best is None:
            raise DataError("too few PSD bins for a break-frequency search; widen the band")
        _, level, slope, intercept = best
        bounds = PaperPSD.PARAMETERS
        return {
            "A0": float(np.clip(level, bounds["A0"].lower, bounds["A0"].upper)),
            "a": float(np.clip(slope, bounds["a"].lower, bounds["a"].upper)),
            "b": float(np.clip(intercept, bounds["b"].lower, bounds["b"].upper)),
        }

    # -- fitting --------------------------------------------------------------------------
    def fit_series(self, eta: ArrayLike, sample_rate_hz: float) -> PSDFit:
        """Welch estimate of ``eta`` (:func:`welch_psd`) followed by :meth:`fit`."""
        series = _finite_1d(eta, "eta")
        if series.size and np.ptp(series) == 0.0:
            raise DataError("eta is constant: its PSD is zero and there is nothing to fit")
        estimate = welch_psd(series, sample_rate_hz, segment_seconds=self.segment_seconds)
        frequencies, psd = estimate.frequencies, estimate.psd
        if self.f_min is None:
            # Removing each segment's mean depletes the first non-zero bin (it lies inside
            # the window's main lobe around DC: -0.25 in log S in a twin experiment), so the
            # default band starts at the second one.
            frequencies, psd = frequencies[2:], psd[2:]
        self.fit(frequencies, psd, dof=estimate.dof, bin_correlation=estimate.bin_correlation)
        self.welch_ = estimate
        self.frequencies_all_ = estimate.frequencies
        self.psd_all_ = estimate.psd
        return self

    def fit(
        self,
        frequencies: ArrayLike,
        psd: ArrayLike,
        *,
        dof: float | None = None,
        bin_correlation: Sequence[float] = (1.0,),
    ) -> PSDFit:
        """Fit Eq. (15) to a one-sided PSD [1/Hz] sampled at ``frequencies`` [Hz].

        Parameters
        ----------
        frequencies, psd
            The measured PSD (bins outside ``[f_min, f_max]`` and at 0 Hz are ignored).
        dof
            Equivalent chi-square degrees of freedom per bin (for the bias correction).
        bin_correlation
            Correlation of the log-PSD errors of bins 0, 1, 2, ... apart (for the standard
            errors; ``(1.0,)`` means independent bins).
        """
        f_all = _finite_1d(frequencies, "frequencies")
        s_all = _finite_1d(psd, "psd")
        f, s = self._band(f_all, s_all)
        self.welch_: Any = None
        bias = 0.0
        if dof is not None and self.bias_correction:
            if not (math.isfinite(dof) and dof > 0.0):
                raise DataError(f"dof must be positive, got {dof}")
            bias = float(scipy.special.digamma(dof / 2.0) - math.log(dof / 2.0))
        x = np.log(f)
        y = np.log(s) - bias
        weights = self._log_weights(f)

        start = dict(self.initial) if self.initial is not None else self.guess(f, s)
        missing = [name for name in FITTED if name not in start]
        if missing:
            raise FitError(f"initial values lack {', '.join(missing)}; give A0, a and b")
        theta0 = np.array([float(start[name]) for name in FITTED])

        solution, status, iterations = self._solve(x, y, weights, theta0)
        A0, a, b = (float(v) for v in solution)  # noqa: N806 - the paper's symbols
        model = PaperPSD.continuous(A0, a, b)
        self.initial_ = {name: float(v) for name, v in zip(FITTED, theta0, strict=True)}
        self.params_ = {"f0": model.f0, "A0": A0, "a": a, "b": b}
        self.model_ = model
        self.ipopt_status_ = status
        self.n_iterations_ = iterations
        self.frequencies_all_ = f_all
        self.psd_all_ = s_all
        self.frequencies_ = f
        self.psd_ = np.exp(y)
        self.model_psd_ = model(f)
        self.weights_ = weights
        self.log_bias_ = bias

        residual = y - model.log_psd(f)
        total = np.sum(weights * (y - np.sum(weights * y)) ** 2)
        self.rmse_loglog_ = float(np.sqrt(np.sum(weights * residual**2)))
        self.r2_loglog_ = float(1.0 - np.sum(weights * residual**2) / total)
        self.std_errors_ = self._standard_errors(x, residual, weights, model, bin_correlation)
        logger.info(
            "PSD fit %s: %s (%s, %d iterations, rmse %.3g)",
            self.params_,
            self.std_errors_,
            status,
            iterations,
            self.rmse_loglog_,
        )
        return self

    def _solve(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        weights: NDArray[np.float64],
        theta0: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], str, int]:
        theta = casadi.SX.sym("theta", 3)
        sharpness = casadi.SX.sym("sharpness")
        A0, a, b = theta[0], theta[1], theta[2]  # noqa: N806
        tail = a * casadi.DM(x) + b
        level = A0 * casadi.DM.ones(x.size)
        # Numerically stable smooth minimum: min(u, v) - log(1 + exp(-k |u - v|)) / k.
        gap = casadi.fabs(level - tail)
        model = casadi.fmin(level, tail) - casadi.log1p(casadi.exp(-sharpness * gap)) / sharpness
        residual = casadi.DM(y) - model
        objective = 0.5 * casadi.sum1(casadi.DM(weights) * residual**2)
        log_f0 = (A0 - b) / a  # continuity; kept inside the f0 bounds by a constraint
        problem = {"x": theta, "p": sharpness, "f": objective, "g": log_f0}
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": int(self.max_iter),
            "ipopt.tol": float(self.tol),
        }
        solver = casadi.nlpsol("psd", "ipopt", problem, options)
        parameters = PaperPSD.PARAMETERS
        lower = [parameters[name].lower for name in FITTED]
        upper = [parameters[name].upper for name in FITTED]
        log_f0_bounds = (math.log(parameters["f0"].lower), math.log(parameters["f0"].upper))
        current = np.clip(theta0, lower, upper)
        status, iterations = "", 0
        for stage in self.sharpness:
            result = solver(
                x0=current,
                p=float(stage),
                lbx=lower,
                ubx=upper,
                lbg=log_f0_bounds[0],
                ubg=log_f0_bounds[1],
            )
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            iterations += int(stats.get("iter_count", 0))
            if not stats.get("success", False):
                raise FitError(
                    f"Ipopt failed on the PSD fit (return status {status!r} at sharpness "
                    f"{stage:g}, start {dict(zip(FITTED, theta0, strict=True))}); check that "
                    "the PSD shows a flat part and a decaying tail inside the band, adjust "
                    "f_max, or give `initial` values closer to the data"
                )
            current = np.asarray(result["x"]).ravel()
        return current, status, iterations

    @staticmethod
    def _standard_errors(
        x: NDArray[np.float64],
        residual: NDArray[np.float64],
        weights: NDArray[np.float64],
        model: PaperPSD,
        bin_correlation: Sequence[float],
    ) -> dict[str, float]:
        # Weighted least squares with correlated errors: Cov = H^-1 J'W Sigma W J H^-1, with
        # H = J'WJ, Sigma = sigma^2 R (R banded from the window leakage), sigma^2 estimated
        # from the residual scatter. Assumes the model is adequate (residuals are noise).
        below = x < math.log(model.f0)
        jacobian = np.zeros((x.size, 3))
        jacobian[below, 0] = 1.0
        jacobian[~below, 1] = x[~below]
        jacobian[~below, 2] = 1.0
        if below.sum() < 2 or (~below).sum() < 3:
            nan = float("nan")
            return {"f0": nan, "A0": nan, "a": nan, "b": nan}
        sigma2 = float(np.sum(residual**2) / (x.size - 3))
        correlation = np.eye(x.size)
        for offset, rho in enumerate(bin_correlation[1:], start=1):
            if offset >= x.size:
                break
            correlation += np.diag(np.full(x.size - offset, rho), offset)
            correlation += np.diag(np.full(x.size - offset, rho), -offset)
        weighted = jacobian * weights[:, None]
        hessian_inverse = np.linalg.inv(jacobian.T @ weighted)
        covariance = sigma2 * hessian_inverse @ (weighted.T @ correlation @ weighted)
        covariance = covariance @ hessian_inverse
        errors = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
        A0, a, b = model.A0, model.a, model.b  # noqa: N806
        # Delta method for f0 = exp((A0 - b) / a).
        gradient = model.f0 * np.array([1.0 / a, -(A0 - b) / a**2, -1.0 / a])
        f0_error = float(math.sqrt(max(gradient @ covariance @ gradient, 0.0)))
        return {
            "f0": f0_error,
            "A0": float(errors[0]),
            "a": float(errors[1]),
            "b": float(errors[2]),
        }
