"""The Ipopt fit of Eq. (15) to the PSD of the torque fluctuation ``eta`` (Fig. 6).

Workflow: ``eta = T_measured / T_law - 1`` and a Welch estimate of its one-sided PSD
(:func:`~drillid.identify.spectrum.eta_from_torque`, :func:`~drillid.identify.spectrum.welch_psd`),
then a least-squares fit of Eq. (15) in log-log space with Ipopt through CasADi (:class:`PSDFit`,
whose :meth:`~PSDFit.fit_series` does the Welch step itself).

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

Sensor noise
------------
White measurement noise ``e`` on the torque enters ``eta = T / T_law - 1`` as ``e / T_law``: a
constant floor ``N`` in the PSD. With the paper's PSD and 30-120 N m of noise on a 7 kN m
torque the eta tail sinks below the floor at 2.2-0.9 Hz, and a fit of Eq. (15) alone reads the
floor as the tail (twin at 60 N m: slope -1.9 instead of -3.13, intervals missing the truth by
ten standard errors). The model fitted is therefore ``log(S_eta(f) + N)`` with ``N >= 0``
optimised together with ``(A0, a, b)``. ``N`` is scaled by a level of the data (so its unknown
is of order one), its upper bound is ten times the largest PSD in the band, and on clean data
it goes to its lower bound 0, which is then reported as such (``noise_at_bound_``). Two starts
are solved, the best profile with and the best without a floor (the two explanations of a
flattening spectrum are separate local minima); the lower objective wins. Only ``S_eta`` is
the fluctuation: :attr:`PSDFit.model_` (what drillid calibrate writes for simulations) never
contains ``N``.

Band
----
:meth:`PSDFit.fit_series` fits up to ``min(5 Hz, 0.1 * Nyquist)`` by default (2.5 Hz at
50 Hz). Field records are often smoothed before they are written (a window average:
``drillid synth`` applies a 0.1 s moving average, 5 samples at 50 Hz, which removes 3 % of the
power at 1 Hz, 18 % at 2.5 Hz and 58 % at 5 Hz), and a flat floor cannot follow that roll-off:
fitted to 5 Hz on such twins the floor drops by a fifth and the slope moves by up to 0.4; to
0.1 Nyquist the mean slope over seeds stays within 0.1 of the truth at 0-120 N m of noise. A
roll-off check then guards against heavier smoothing: while the top 0.1 decade of the band, or
the 0.1 decade just above it (the fitted model extrapolated), lies more than 0.15 (and four
standard errors) below the model, the edge is lowered by 0.1 decade, not below 3 f0, and the fit
repeated (``band_note_`` says what happened; twins low-passed at 1.5 Hz: the edge ends near
1 Hz and the mean slope within 0.1 of the truth). A given ``f_max`` is used as is (a roll-off is
only reported). With a zero-phase low-pass applied before the fit (``drillid calibrate
--lowpass``) the band should end at about half its cut-off, which drillid calibrate does.

Standard errors
---------------
Sandwich estimate for weighted least squares with correlated errors: the variance of the log
residuals (the larger of their scatter and the Welch value ``trigamma(nu / 2)``: the scatter
of a few hundred correlated bins fluctuates by +-15 % from fit to fit, and a misfit can only
add to the Welch value), and the correlation of neighbouring Welch bins for the actual window
and overlap (with the cross-segment terms; Hann, 50 %: 0.458, 0.039 for bins one and two
apart). A floor on its bound is held there. Coverage of the 95 % intervals of f0, A0, a, b
over seeded twins (paper's PSD, 30, 60, 120 N m of white noise on 7 kN m, 50 Hz): 0.90-0.95
per parameter and level over 100 seeds of 1200 s, 0.95-1.0 (standard errors 15-20 % large)
over 60 seeds of 3600 s; tests/identify/test_psdfit.py checks 30 seeds of 1200 s.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import casadi
import numpy as np
import scipy.special
from numpy.typing import ArrayLike, NDArray

from drillid.errors import DataError, FitError
from drillid.identify.spectrum import finite_series, welch_psd
from drillid.model.psd import PaperPSD

logger = logging.getLogger(__name__)

__all__ = ["PSDFit", "nyquist_fraction_for"]

#: Names of the fitted parameters of the eta model (f0 follows from continuity).
FITTED = ("A0", "a", "b")
#: Name of the white noise floor [1/Hz] in starting values.
NOISE = "noise_psd"
#: Upper band edge [Hz] used by default when the Nyquist frequency allows it (the paper's Fig. 6
#: goes to a few Hz, and eta is far below any sensor noise above that).
DEFAULT_F_MAX = 5.0
#: A floor that changes the model by less than this in log S everywhere in the band cannot be
#: told from none (Ipopt's barrier keeps a bound-active unknown a little inside its bound, and
#: the objective is flat there): it is reported as the lower bound 0.
_AT_BOUND = 1e-3
#: Roll-off check of the default band: the top ``_ROLLOFF_WIDTH`` of the band in log f (0.1
#: decade), and as much just above it, may not lie more than ``_ROLLOFF_DROP`` (and
#: ``_ROLLOFF_SIGMAS`` standard errors) below the model;
#: otherwise f_max is lowered by ``_ROLLOFF_FACTOR`` (at most ``_ROLLOFF_STEPS`` times, never
#: below ``_ROLLOFF_MIN_BREAKS`` f0).
_ROLLOFF_WIDTH = 0.1 * math.log(10.0)
_ROLLOFF_DROP = 0.15
_ROLLOFF_SIGMAS = 4.0
_ROLLOFF_FACTOR = 10.0**-0.1
_ROLLOFF_STEPS = 12
_ROLLOFF_MIN_BREAKS = 3.0
#: Smallest smooth-minimum sharpness whose solution is accepted when a later continuation stage
#: fails (model within log(2) / 100 = 0.007 of the exact minimum).
_ACCEPTABLE_SHARPNESS = 100.0

#: Level of the confidence intervals reported in summaries.
CONFIDENCE_LEVEL = 0.95

#: Fewest frequency bins in the fitted band.
_MIN_BINS = 10
#: Default band edge, as a fraction of the Nyquist frequency, for a record whose torque noise
#: is white from sample to sample (not smoothed before it was written,
#: :func:`drillid.data.preprocess.sample_whiteness`): its floor is flat up to the Nyquist
#: frequency, and the band reaches where it dominates eta (:func:`nyquist_fraction_for`).
UNSMOOTHED_NYQUIST_FRACTION = 0.4
#: Default band edge, as a fraction of the Nyquist frequency, for a record smoothed before it
#: was written (module notes, "Band").
SMOOTHED_NYQUIST_FRACTION = 0.1


def nyquist_fraction_for(torque: ArrayLike) -> float:
    """The default band edge (a fraction of Nyquist) for a record with this torque channel:
    :data:`UNSMOOTHED_NYQUIST_FRACTION` when its noise is white from sample to sample
    (:func:`drillid.data.prepared.written_unsmoothed`), else
    :data:`SMOOTHED_NYQUIST_FRACTION` (module notes, "Band").

    Measured on unsmoothed records of the independent generator (tests/twins; 300 s, 120 N m):
    up to 0.1 Nyquist (2.5 Hz at 50 Hz) the floor and eta's tail are not told apart and the fit
    without a floor wins (slope -1.6, floor 0); up to 5 Hz the floor is flat over an octave.
    """
    from drillid.data.prepared import written_unsmoothed

    if written_unsmoothed(np.asarray(torque, dtype=float)):
        return UNSMOOTHED_NYQUIST_FRACTION
    return SMOOTHED_NYQUIST_FRACTION


@functools.lru_cache(maxsize=16)
def _solver(n_bins: int, max_iter: int, tol: float) -> casadi.Function:
    """Ipopt solver of the joint fit for ``n_bins`` bins, data passed as parameters.

    The data are NLP parameters and the per-bin residual is one small SX function mapped over
    the bins, so building the solver (and its exact Hessian) costs the same for 100 or 10 000
    bins, and repeated fits with the same number of bins (Monte Carlo, coverage studies) reuse
    it.
    """
    theta = casadi.SX.sym("theta", 4)
    sharpness, log_reference = casadi.SX.sym("sharpness"), casadi.SX.sym("log_reference")
    x, y, w = casadi.SX.sym("x"), casadi.SX.sym("y"), casadi.SX.sym("w")
    per_bin = casadi.Function(
        "psd_bin",
        [theta, sharpness, log_reference, x, y, w],
        [0.5 * w * (y - _log_model_casadi(theta, sharpness, log_reference, x)) ** 2],
    )
    mapped = per_bin.map(n_bins, "serial")
    unknowns = casadi.MX.sym("theta", 4)
    # data = [sharpness, log reference level, objective scale, x (n), y (n), weights (n)]
    data = casadi.MX.sym("data", 3 + 3 * n_bins)
    rows = [data[3 + k * n_bins : 3 + (k + 1) * n_bins].T for k in range(3)]
    objective = casadi.sum2(mapped(unknowns, data[0], data[1], *rows)) / data[2]
    log_f0 = (unknowns[0] - unknowns[2]) / unknowns[1]  # continuity; bounded by a constraint
    options = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(max_iter),
        "ipopt.tol": float(tol),
        "expand": True,
    }
    problem = {"x": unknowns, "p": data, "f": objective, "g": log_f0}
    return casadi.nlpsol("psd", "ipopt", problem, options)


def _log_model_casadi(theta: Any, sharpness: Any, log_reference: Any, x: Any) -> Any:
    """``log(S_eta + N)`` with the smooth minimum (CasADi); ``N = noise * exp(log_reference)``."""
    level, slope, intercept, noise = theta[0], theta[1], theta[2], theta[3]
    tail = slope * x + intercept
    # Numerically stable smooth minimum: min(u, v) - log(1 + exp(-k |u - v|)) / k.
    gap = casadi.fabs(level - tail)
    log_eta = casadi.fmin(level, tail) - casadi.log1p(casadi.exp(-sharpness * gap)) / sharpness
    # Written relative to the reference level, so the noise unknown is of order one.
    return log_reference + casadi.log(casadi.exp(log_eta - log_reference) + noise)


class PSDFit:
    """Fit of Eq. (15) plus a white sensor-noise floor to a measured PSD, with Ipopt.

    The fitted model is ``S(f) = S_eta(f) + N``: ``S_eta`` the broken power law of Eq. (15)
    (continuous at ``f0``) and ``N`` a constant floor, the white measurement noise seen
    through ``eta = T / T_law - 1``. Only ``S_eta`` describes the physical fluctuation and goes
    into :attr:`model_`; ``N`` is reported on its own (:attr:`noise_psd_`,
    :attr:`noise_std_`, :attr:`noise_std_Nm_`).

    Parameters
    ----------
    f_max
        Upper end [Hz] of the fitted band. Default (None): in :meth:`fit_series`,
        ``min(5 Hz, nyquist_fraction * Nyquist)`` followed by the roll-off check (module notes,
        "Band"); in :meth:`fit`, 5 Hz. A given ``f_max`` is used as is (a roll-off is only
        logged).
    f_min
        Lower end [Hz]; default the lowest non-zero frequency given (in :meth:`fit_series`,
        the second lowest, because detrending depletes the first Welch bin).
    noise
        Fit the white noise floor ``N >= 0`` together with Eq. (15). False fixes ``N = 0``
        (the model of the paper, right only for noise-free records).
    nyquist_fraction
        Default upper band edge as a fraction of the Nyquist frequency, for records smoothed
        before they were written (a moving average rolls the noise floor off well below
        Nyquist).
    initial
        Starting values ``{"A0", "a", "b"}`` and optionally ``"noise_psd"`` [1/Hz]; default
        :meth:`guess` on the data.
    sharpness
        Continuation of the smooth-minimum sharpness (1 / width in log S units).
    bias_correction
        Remove the mean of ``log(chi2_nu / nu)`` (``psi(nu/2) - log(nu/2)``) from the log
        PSD when the degrees of freedom are known, so ``A0``, ``b`` and ``N`` are not biased
        low.
    segment_seconds
        Welch segment length used by :meth:`fit_series` (see
        :func:`~drillid.identify.spectrum.welch_psd`).
    max_iter, tol
        Ipopt settings.

    Attributes
    ----------
    params_ : dict
        ``f0, A0, a, b`` of the eta part (``f0 = exp((A0 - b) / a)``).
    std_errors_ : dict
        Standard errors of ``f0, A0, a, b`` (sandwich estimate with the residual scatter and
        the bin correlation of the Welch estimate; ``f0`` by the delta method). NaN when the
        band does not determine them.
    model_ : PaperPSD
        Fitted eta model (``scale = 1``), without the noise floor: this is what simulations
        use.
    covariance_ : numpy.ndarray or None
        The sandwich covariance behind :attr:`std_errors_`, over ``A0, a, b`` and, when the
        floor is fitted and off its bound, ``N`` [1/Hz] (None when the band does not
        determine them).
    noise_psd_, noise_psd_std_error_ : float
        The noise floor ``N`` [1/Hz, one-sided, eta units] and its standard error (NaN when
        the floor sits on its lower bound 0 or is not fitted).
    noise_std_ : float
        Standard deviation of the white noise at the sample rate that makes the floor,
        ``sqrt(N fs / 2 / used_fraction)`` (eta units; :meth:`fit_series` only, else NaN). On
        a smoothed record it is the noise before the smoothing (the floor is read below the
        roll-off).
    noise_std_Nm_ : float or None
        The same in N m, ``noise_std_ * torque_level_Nm_``, when the law torque is known: the
        equivalent white torque noise, i.e. the sensor noise plus whatever else in
        ``T - T_law`` is white at these frequencies (on real records, part of the law's misfit
        and of the speed noise seen through the law).
    torque_level_Nm_ : float or None
        Effective torque level ``1 / sqrt(mean(T_law**-2))`` over the valid samples (the noise
        in eta is ``e / T_law``).
    used_fraction_ : float
        Fraction of samples where eta is defined (``valid``); 1 from :meth:`fit`.
    noise_at_bound_ : bool
        True when the floor sits on its lower bound 0: not fitted, or no floor detected (one
        that changes ``log S`` by less than 1e-3 anywhere in the band is reported as 0).
    ipopt_status_ : str
        Ipopt return status of the last accepted continuation stage of the chosen start.
    sharpness_ : float
        Smooth-minimum sharpness of that stage (the last one, unless Ipopt failed on it after
        a stage of at least 100 succeeded).
    initial_ : dict
        Starting values of the chosen start (``noise_psd`` in 1/Hz).
    n_starts_ : int
        Starts solved (the lowest objective wins).
    band_ : tuple of float
        Fitted band ``(f_min, f_max)`` [Hz] as used (bin frequencies).
    band_note_ : str
        How the upper edge was chosen (default rule, given, lowered by the roll-off check).
    warnings_ : list of str
        Problems of the band found by the roll-off check that it could not resolve.
    frequencies_, psd_, model_psd_, total_psd_, weights_ : ndarray
        Band frequencies, measured PSD (bias corrected if applicable), the eta model PSD, the
        total model ``S_eta + N`` (what is fitted to ``psd_``) and the weights.
    r2_loglog_, rmse_loglog_ : float
        Weighted R^2 and RMS residual of ``log S`` against the total model over the band.
    frequencies_all_, psd_all_ : ndarray
        Everything given (for plots outside the band).
    welch_ : drillid.identify.spectrum.WelchEstimate or None
        The estimate made by :meth:`fit_series`.
    """

    def __init__(
        self,
        f_max: float | None = None,
        f_min: float | None = None,
        *,
        noise: bool = True,
        nyquist_fraction: float = SMOOTHED_NYQUIST_FRACTION,
        initial: Mapping[str, float] | None = None,
        sharpness: Sequence[float] = (3.0, 10.0, 30.0, 100.0, 1000.0),
        bias_correction: bool = True,
        segment_seconds: float | None = None,
        max_iter: int = 500,
        tol: float = 1e-10,
    ) -> None:
        self.f_max = f_max
        self.f_min = f_min
        self.noise = noise
        self.nyquist_fraction = nyquist_fraction
        self.initial = initial
        self.sharpness = sharpness
        self.bias_correction = bias_correction
        self.segment_seconds = segment_seconds
        self.max_iter = max_iter
        self.tol = tol

    # -- data preparation -----------------------------------------------------------------
    def _upper_edge(self, nyquist_hz: float | None) -> float:
        """The band's upper edge: ``f_max`` if given, else the default rule."""
        if self.f_max is not None:
            if not (math.isfinite(self.f_max) and self.f_max > 0.0):
                raise DataError(f"f_max must be a positive frequency in Hz, got {self.f_max}")
            return float(self.f_max)
        if nyquist_hz is None:
            return DEFAULT_F_MAX
        if not 0.0 < self.nyquist_fraction <= 1.0:
            raise DataError(f"nyquist_fraction must lie in (0, 1], got {self.nyquist_fraction}")
        return min(DEFAULT_F_MAX, self.nyquist_fraction * nyquist_hz)

    def _band(
        self, frequencies: ArrayLike, psd: ArrayLike, f_max: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        f = finite_series(frequencies, "frequencies")
        s = finite_series(psd, "psd")
        if f.shape != s.shape:
            raise DataError(f"frequencies {f.shape} and psd {s.shape} differ in shape")
        upper = self._upper_edge(None) if f_max is None else f_max
        f_min = self.f_min if self.f_min is not None else 0.0
        keep = (f > 0.0) & (f >= f_min) & (f <= upper)
        order = np.argsort(f[keep])
        f_band, s_band = f[keep][order], s[keep][order]
        if f_band.size < _MIN_BINS:
            raise DataError(
                f"only {f_band.size} PSD bins in the band [{f_min:g}, {upper:g}] Hz; need "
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

    @staticmethod
    def _profile(
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        weights: NDArray[np.float64],
        floors: Sequence[float],
    ) -> list[tuple[float, float, float, float, float]]:
        """Best ``(residual, A0, a, b, N)`` of a break-frequency search for each floor ``N``.

        For a given floor, the eta part is ``S - N`` where it clearly exceeds the floor; ``A0``
        is its weighted mean log below the break and ``(a, b)`` its weighted regression line
        above; the residual is that of the full model ``log(S_eta + N)``.
        """
        results = []
        # Candidate breaks: the first bin at or above each point of a log grid (x is sorted).
        splits = np.unique(np.searchsorted(x, np.linspace(x[0], x[-1], 42)[1:-1]))
        for floor in floors:
            excess = np.exp(y) - floor
            # Bins within a factor 2 of the floor say little about the eta part.
            usable = excess > floor
            log_excess = np.log(np.where(usable, excess, 1.0))
            w = np.where(usable, weights, 0.0)
            # Weighted sums below each split (prefix sums) and above it (totals minus them).
            sums = np.vstack([w, w * x, w * x**2, w * log_excess, w * x * log_excess])
            prefix = np.concatenate([np.zeros((5, 1)), np.cumsum(sums, axis=1)], axis=1)
            below = prefix[:, splits]
            above = prefix[:, -1:] - below
            counts = np.concatenate([[0], np.cumsum(usable)])
            enough = (counts[splits] >= 3) & (counts[-1] - counts[splits] >= 3)
            spread = above[2] * above[0] - above[1] ** 2
            enough &= (below[0] > 0.0) & (spread > 1e-12 * np.maximum(above[0] ** 2, 1e-300))
            if not enough.any():
                continue
            below, above, spread = below[:, enough], above[:, enough], spread[enough]
            level = below[3] / below[0]
            slope = (above[0] * above[4] - above[1] * above[3]) / spread
            intercept = (above[3] - slope * above[1]) / above[0]
            log_eta = np.minimum(level[:, None], slope[:, None] * x + intercept[:, None])
            model = np.log(np.exp(log_eta) + floor)
            residual = np.sum(weights * (y - model) ** 2, axis=1)
            best = int(np.argmin(residual))
            results.append((float(residual[best]), float(level[best]), float(slope[best]),
                            float(intercept[best]), float(floor)))
        return results

    def _starts(
        self, x: NDArray[np.float64], y: NDArray[np.float64], weights: NDArray[np.float64]
    ) -> list[dict[str, float]]:
        """Starting points, best first: the best profile with a floor and the best without."""
        floors = [0.0]
        if self.noise:
            # Candidate floors around the lowest part of the measured spectrum.
            low = float(np.quantile(y, 0.05))
            floors += [math.exp(low + shift) for shift in (-3.0, -1.5, -0.7, -0.3, 0.0, 0.3)]
        results = self._profile(x, y, weights, floors)
        if not results:
            raise DataError("too few PSD bins for a break-frequency search; widen the band")
        bounds = PaperPSD.PARAMETERS
        ranked = sorted(results)
        # The best start, and the best one of the other kind (with / without a floor): the
        # two explanations of a flattening spectrum are separate local minima.
        chosen = [ranked[0]]
        chosen += [r for r in ranked if (r[4] == 0.0) != (ranked[0][4] == 0.0)][:1]
        starts = []
        for _, level, slope, intercept, floor in chosen:
            starts.append({
                "A0": float(np.clip(level, bounds["A0"].lower, bounds["A0"].upper)),
                "a": float(np.clip(slope, bounds["a"].lower, bounds["a"].upper)),
                "b": float(np.clip(intercept, bounds["b"].lower, bounds["b"].upper)),
                NOISE: floor,
            })
        return starts

    def guess(self, frequencies: ArrayLike, psd: ArrayLike) -> dict[str, float]:
        """Starting values from a profile search over the break frequency and the floor.

        For each candidate floor ``N`` (0 and a few levels around the low end of the measured
        spectrum) and each candidate break on a log grid inside the band, ``A0`` is the
        weighted mean of ``log(S - N)`` below the break and ``(a, b)`` the weighted regression
        line above it (bins where ``S > 2 N``); the candidate with the smallest weighted
        residual of the full model wins. Values are clipped to the bounds.
        """
        f, s = self._band(frequencies, psd)
        x, y = np.log(f), np.log(s)
        return self._starts(x, y, self._log_weights(f))[0]

    # -- fitting --------------------------------------------------------------------------
    def fit_series(
        self,
        eta: ArrayLike,
        sample_rate_hz: float,
        *,
        valid: ArrayLike | None = None,
        torque_law: float | ArrayLike | None = None,
    ) -> PSDFit:
        """Welch estimate of ``eta`` (:func:`~drillid.identify.spectrum.welch_psd`), then fit.

        Parameters
        ----------
        eta
            The fluctuation series, uniformly sampled.
        sample_rate_hz
            Its sampling rate [Hz].
        valid
            Samples where ``eta`` is defined (for instance the law fit's slip samples). The
            others, and NaN, are bridged by linear interpolation so that Welch sees a uniform
            series; bridged samples hold no noise, so the noise standard deviation is
            corrected by the fraction used. Without it NaN is an error.
        torque_law
            The law's torque [N m] on the same samples (or one typical value): converts the
            noise floor into N m (:attr:`noise_std_Nm_`).
        """
        if valid is None:
            series = finite_series(eta, "eta")
            used = np.ones(series.size, dtype=bool)
        else:
            raw = np.asarray(eta, dtype=np.float64)
            used = np.asarray(valid, dtype=bool)
            if raw.ndim != 1 or used.shape != raw.shape:
                raise DataError(
                    f"eta {raw.shape} and valid {used.shape} must be 1-D of the same length"
                )
            used = used & np.isfinite(raw)
            if not used.any():
                raise DataError("eta has no valid sample; nothing to estimate a PSD from")
            index = np.arange(raw.size)
            series = np.interp(index, index[used], raw[used])
        if series.size and np.ptp(series) == 0.0:
            raise DataError("eta is constant: its PSD is zero and there is nothing to fit")
        level = None if torque_law is None else _torque_level(torque_law, used)
        estimate = welch_psd(series, sample_rate_hz, segment_seconds=self.segment_seconds)
        frequencies, psd = estimate.frequencies, estimate.psd
        if self.f_min is None:
            # Removing each segment's mean depletes the first non-zero bin (it lies inside
            # the window's main lobe around DC: -0.25 in log S in a twin experiment), so the
            # default band starts at the second one.
            frequencies, psd = frequencies[2:], psd[2:]
        f_max = self._upper_edge(0.5 * float(sample_rate_hz))
        notes = [
            f"f_max {f_max:.3g} Hz "
            + ("(given)" if self.f_max is not None else
               f"(default: min({DEFAULT_F_MAX:g} Hz, {self.nyquist_fraction:g} x Nyquist))")
        ]
        previous: dict[str, Any] | None = None
        warnings: list[str] = []
        for _ in range(_ROLLOFF_STEPS):
            try:
                self.fit(
                    frequencies,
                    psd,
                    dof=estimate.dof,
                    bin_correlation=estimate.bin_correlation,
                    f_max=f_max,
                )
            except (DataError, FitError) as error:
                if previous is None:
                    raise
                # A narrower band that cannot be fitted: the last band that could stands.
                self.__dict__.clear()
                self.__dict__.update(previous)
                notes.append(f"not lowered further ({error})")
                warnings.append(notes[-1])
                logger.warning("PSD fit: %s", notes[-1])
                break
            drop = self._rolloff(estimate.bin_correlation)
            if drop is None:
                break
            lower = f_max * _ROLLOFF_FACTOR
            if self.f_max is not None or lower < _ROLLOFF_MIN_BREAKS * self.params_["f0"]:
                hint = ("give a lower f_max" if self.f_max is not None else
                        f"the band is not lowered below {_ROLLOFF_MIN_BREAKS:g} f0; the slope "
                        "may be biased steep")
                notes.append(
                    f"the PSD falls {-drop:.2f} below the model at the upper band edge (a "
                    f"smoothed or filtered record?); {hint}"
                )
                warnings.append(notes[-1])
                logger.warning("PSD fit: %s", notes[-1])
                break
            notes.append(
                f"lowered to {lower:.3g} Hz: the PSD falls {-drop:.2f} below the model at the "
                "upper band edge (roll-off of a smoothed or filtered record)"
            )
            logger.info("PSD fit: f_max %s", notes[-1])
            previous = dict(self.__dict__)
            f_max = lower
        self.band_note_ = "; ".join(notes)
        self.warnings_ = warnings
        self.welch_ = estimate
        self.frequencies_all_ = estimate.frequencies
        self.psd_all_ = estimate.psd
        self.sample_rate_hz_ = float(sample_rate_hz)
        self.used_fraction_ = float(np.mean(used))
        self.torque_level_Nm_ = level
        self.noise_std_ = math.sqrt(
            self.noise_psd_ * sample_rate_hz / 2.0 / self.used_fraction_
        )
        self.noise_std_Nm_ = None if level is None else self.noise_std_ * level
        logger.info(
            "PSD noise floor %.3g /Hz: white noise std %.3g in eta%s",
            self.noise_psd_,
            self.noise_std_,
            "" if level is None else f" = {self.noise_std_Nm_:.3g} N m",
        )
        return self

    def fit(
        self,
        frequencies: ArrayLike,
        psd: ArrayLike,
        *,
        dof: float | None = None,
        bin_correlation: Sequence[float] = (1.0,),
        f_max: float | None = None,
    ) -> PSDFit:
        """Fit ``S_eta + N`` (Eq. 15 plus a white floor) to a one-sided PSD [1/Hz].

        Parameters
        ----------
        frequencies, psd
            The measured PSD (bins outside ``[f_min, f_max]`` and at 0 Hz are ignored).
        dof
            Equivalent chi-square degrees of freedom per bin (for the bias correction).
        bin_correlation
            Correlation of the log-PSD errors of bins 0, 1, 2, ... apart (for the standard
            errors; ``(1.0,)`` means independent bins).
        f_max
            Upper band edge overriding the instance's rule (used by :meth:`fit_series`, which
            knows the Nyquist frequency).
        """
        f_all = finite_series(frequencies, "frequencies")
        s_all = finite_series(psd, "psd")
        f, s = self._band(f_all, s_all, f_max)
        self.welch_: Any = None
        bias = 0.0
        if dof is not None and self.bias_correction:
            if not (math.isfinite(dof) and dof > 0.0):
                raise DataError(f"dof must be positive, got {dof}")
            bias = float(scipy.special.digamma(dof / 2.0) - math.log(dof / 2.0))
        x = np.log(f)
        y = np.log(s) - bias
        weights = self._log_weights(f)
        # The floor is optimised relative to the level at the top of the band (where a floor
        # shows, and which it cannot exceed by much), so that its unknown is of order one
        # whatever the units of eta, with a bound of the same order: ten times that level.
        log_reference = float(np.mean(y[x >= x[-1] - _ROLLOFF_WIDTH]))
        reference = math.exp(log_reference)
        noise_upper = 10.0 if self.noise else 0.0

        starts = self._initial_points(x, y, weights)
        candidates = []
        failures = []
        for start in starts:
            theta0 = np.array([*(start[name] for name in FITTED), start[NOISE] / reference])
            try:
                candidates.append(
                    (*self._solve(x, y, weights, theta0, log_reference, noise_upper), start)
                )
            except FitError as error:
                failures.append(str(error))
        if not candidates:
            raise FitError(failures[0])
        solution, objective, status, iterations, sharpness, start = min(
            candidates, key=lambda c: c[1]
        )
        A0, a, b, noise = (float(v) for v in solution)  # noqa: N806 - the paper's symbols
        model = _continuous_model(A0, a, b)
        if noise * reference <= _AT_BOUND * float(np.min(model(f))):
            noise = 0.0  # log(1 + N / S_eta) < _AT_BOUND in the whole band: the bound
        self.initial_ = {name: float(start[name]) for name in (*FITTED, NOISE)}
        self.params_ = {"f0": model.f0, "A0": A0, "a": a, "b": b}
        self.model_ = model
        self.noise_psd_ = noise * reference
        self.noise_at_bound_ = noise == 0.0
        self.ipopt_status_ = status
        self.n_iterations_ = iterations
        self.sharpness_ = sharpness
        self.objective_ = objective
        self.n_starts_ = len(starts)
        self.frequencies_all_ = f_all
        self.psd_all_ = s_all
        self.frequencies_ = f
        self.band_ = (float(f[0]), float(f[-1]))
        self.band_note_ = "as given"
        self.warnings_: list[str] = []
        self.psd_ = np.exp(y)
        self.model_psd_ = model(f)
        self.total_psd_ = self.model_psd_ + self.noise_psd_
        self.weights_ = weights
        self.log_bias_ = bias
        # Defined by fit_series (which knows the sample rate and the torque level).
        self.noise_std_ = math.nan
        self.noise_std_Nm_ = None
        self.torque_level_Nm_ = None
        self.sample_rate_hz_ = None
        self.used_fraction_ = 1.0

        residual = y - np.log(self.total_psd_)
        total = np.sum(weights * (y - np.sum(weights * y)) ** 2)
        self.rmse_loglog_ = float(np.sqrt(np.sum(weights * residual**2)))
        self.r2_loglog_ = float(1.0 - np.sum(weights * residual**2) / total)
        # The scatter of log chi2(nu) / nu is known when nu is: trigamma(nu / 2).
        welch_variance = None if dof is None else float(scipy.special.polygamma(1, dof / 2.0))
        errors, noise_error, covariance = self._standard_errors(
            x, residual, weights, model, self.noise_psd_, bin_correlation,
            free_noise=self.noise and not self.noise_at_bound_, welch_variance=welch_variance,
        )
        self.std_errors_ = errors
        self.covariance_ = covariance
        self.noise_psd_std_error_ = noise_error
        if self.noise and self.noise_at_bound_:
            logger.info("PSD fit: no white noise floor detected (N at its lower bound 0)")
        logger.info(
            "PSD fit %s: %s, noise floor %.3g /Hz (%s, %d iterations, rmse %.3g)",
            self.params_,
            self.std_errors_,
            self.noise_psd_,
            status,
            iterations,
            self.rmse_loglog_,
        )
        return self

    def _initial_points(
        self, x: NDArray[np.float64], y: NDArray[np.float64], weights: NDArray[np.float64]
    ) -> list[dict[str, float]]:
        if self.initial is None:
            return self._starts(x, y, weights)
        missing = [name for name in FITTED if name not in self.initial]
        if missing:
            raise FitError(f"initial values lack {', '.join(missing)}; give A0, a and b")
        start = {name: float(self.initial[name]) for name in FITTED}
        if not self.noise:
            start[NOISE] = 0.0
        elif NOISE in self.initial:
            start[NOISE] = float(self.initial[NOISE])
        else:
            start[NOISE] = self._starts(x, y, weights)[0][NOISE]
        return [start]

    def _solve(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        weights: NDArray[np.float64],
        theta0: NDArray[np.float64],
        log_reference: float,
        noise_upper: float,
    ) -> tuple[NDArray[np.float64], float, str, int, float]:
        solver = _solver(x.size, int(self.max_iter), float(self.tol))
        parameters = PaperPSD.PARAMETERS
        lower = np.array([*(parameters[name].lower for name in FITTED), 0.0])
        upper = np.array([*(parameters[name].upper for name in FITTED), noise_upper])
        log_f0_bounds = (math.log(parameters["f0"].lower), math.log(parameters["f0"].upper))
        current = np.clip(theta0, lower, upper)
        # The objective is divided by its value at the start, so that it is of order one: with
        # weights summing to one it is about the Welch variance (0.01-0.1), and Ipopt's first
        # barrier terms (mu = 0.1) would outweigh it and drag the unknowns towards the middle
        # of their boxes.
        scale = max(self._objective(x, y, weights, current, log_reference), 1e-12)
        data = np.concatenate([[0.0, log_reference, scale], x, y, weights])
        status, iterations, objective = "", 0, math.nan
        accepted = math.nan
        for stage in self.sharpness:
            data[0] = float(stage)
            result = solver(
                x0=current, p=data, lbx=lower, ubx=upper,
                lbg=log_f0_bounds[0], ubg=log_f0_bounds[1],
            )
            stats = solver.stats()
            stage_status = str(stats.get("return_status", "unknown"))
            iterations += int(stats.get("iter_count", 0))
            if not stats.get("success", False):
                if accepted >= _ACCEPTABLE_SHARPNESS:
                    # Near the exact kink Ipopt can cycle between bins; the previous stage's
                    # model is within log(2) / sharpness of the exact one, far inside the
                    # Welch scatter, so it is the answer.
                    logger.info(
                        "PSD fit: Ipopt %s at sharpness %g; keeping the solution at %g",
                        stage_status, stage, accepted,
                    )
                    break
                start = {name: float(v) for name, v in zip((*FITTED, "noise"), theta0,
                                                              strict=True)}
                raise FitError(
                    f"Ipopt failed on the PSD fit (return status {stage_status!r} at sharpness "
                    f"{stage:g}, start {start}); check that the PSD shows a flat part and a "
                    "decaying tail inside the band, adjust f_max, or give `initial` values "
                    "closer to the data"
                )
            # Ipopt may end a hair outside a bound (bound_relax_factor); the answer is the
            # projection onto the box, so that no returned value leaves its bounds.
            current = np.clip(np.asarray(result["x"]).ravel(), lower, upper)
            objective = float(result["f"]) * scale
            status, accepted = stage_status, float(stage)
        return current, objective, status, iterations, accepted

    @staticmethod
    def _objective(
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        weights: NDArray[np.float64],
        theta: NDArray[np.float64],
        log_reference: float,
    ) -> float:
        """The least-squares objective with the exact minimum (NumPy twin of the NLP's)."""
        level, slope, intercept, noise = (float(v) for v in theta)
        log_eta = np.minimum(level, slope * x + intercept)
        model = log_reference + np.log(np.exp(log_eta - log_reference) + noise)
        return float(0.5 * np.sum(weights * (y - model) ** 2))

    @staticmethod
    def _standard_errors(
        x: NDArray[np.float64],
        residual: NDArray[np.float64],
        weights: NDArray[np.float64],
        model: PaperPSD,
        noise_psd: float,
        bin_correlation: Sequence[float],
        *,
        free_noise: bool,
        welch_variance: float | None = None,
    ) -> tuple[dict[str, float], float, NDArray[np.float64] | None]:
        # Weighted least squares with correlated errors: Cov = H^-1 J'W Sigma W J H^-1, with
        # H = J'WJ, Sigma = sigma^2 R (R banded from the Welch bin correlation), sigma^2
        # estimated from the residual scatter. Assumes the model is adequate (residuals are
        # noise). A floor on its bound is held there (the constrained estimator's
        # linearisation), so it contributes no column.
        nan = float("nan")
        failed = ({"f0": nan, "A0": nan, "a": nan, "b": nan}, nan, None)
        A0, a, b = model.A0, model.a, model.b  # noqa: N806
        below = x < math.log(model.f0)
        eta = np.exp(np.where(below, A0, a * x + b))
        total = eta + noise_psd
        share = eta / total  # d log(S_eta + N) / d log S_eta
        columns = [np.where(below, share, 0.0), np.where(below, 0.0, share * x),
                   np.where(below, 0.0, share)]
        if free_noise:
            columns.append(1.0 / total)
        jacobian = np.column_stack(columns)
        n_free = jacobian.shape[1]
        if below.sum() < 2 or (~below).sum() < 3 or x.size <= n_free:
            return failed
        sigma2 = float(np.sum(residual**2) / (x.size - n_free))
        if welch_variance is not None:
            # The residual scatter of a few hundred correlated bins fluctuates by +-15 % from
            # fit to fit; the Welch scatter is known from the degrees of freedom, and a misfit
            # can only add to it, so the larger of the two is used.
            sigma2 = max(sigma2, welch_variance)
        # Columns scaled to unit norm before inverting: the floor's column is in Hz, the
        # others are dimensionless, and their norms differ by orders of magnitude.
        norms = np.linalg.norm(jacobian, axis=0)
        if np.any(norms == 0.0):
            return failed
        scaled = jacobian / norms
        weighted = scaled * weights[:, None]
        try:
            hessian_inverse = np.linalg.inv(scaled.T @ weighted)
        except np.linalg.LinAlgError:
            return failed
        middle = _banded_product(weighted, bin_correlation)
        covariance = sigma2 * hessian_inverse @ middle @ hessian_inverse / np.outer(norms, norms)
        if not np.all(np.isfinite(covariance)):
            return failed
        errors = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
        # Delta method for f0 = exp((A0 - b) / a).
        gradient = np.zeros(n_free)
        gradient[:3] = model.f0 * np.array([1.0 / a, -(A0 - b) / a**2, -1.0 / a])
        f0_error = float(math.sqrt(max(gradient @ covariance @ gradient, 0.0)))
        eta_errors = {
            "f0": f0_error,
            "A0": float(errors[0]),
            "a": float(errors[1]),
            "b": float(errors[2]),
        }
        return eta_errors, float(errors[3]) if free_noise else nan, covariance

    def _rolloff(self, bin_correlation: Sequence[float]) -> float | None:
        """The mean log drop below the model at the band's upper edge, or None if none.

        A white floor is flat; a record smoothed before it was written (a moving average, an
        anti-alias or display filter) rolls it off towards Nyquist. Two windows of 0.1 decade
        are checked: the top of the band, and the bins just above it, where the fitted model
        is extrapolated (its floor only if significant); the second sees a roll-off that the
        fit has absorbed inside the band, by a lower floor or a shallower tail. A drop counts
        when its mean exceeds both :data:`_ROLLOFF_DROP` and :data:`_ROLLOFF_SIGMAS` standard
        errors (with the bin correlation): the check is for clear roll-offs; the default band
        already avoids the mild one of a short moving average, and a false alarm would cost
        the floor its best-determined bins.
        """
        x = np.log(self.frequencies_)
        residual = np.log(self.psd_) - np.log(self.total_psd_)
        inflation = 1.0 + 2.0 * float(np.sum(bin_correlation[1:]))
        variance = float(np.mean(residual**2)) * inflation
        x_all = np.log(np.where(self.frequencies_all_ > 0.0, self.frequencies_all_, np.nan))
        above = (x_all > x[-1]) & (x_all <= x[-1] + _ROLLOFF_WIDTH) & (self.psd_all_ > 0.0)
        windows = [residual[x >= x[-1] - _ROLLOFF_WIDTH]]
        # Only a floor that the band determines is extrapolated: a chance floor on clean data
        # (a few bins at the top of the band above the tail) is not there above the band, and
        # lowering the band would not make it any better determined.
        significant = self.noise_psd_ > _ROLLOFF_SIGMAS * self.noise_psd_std_error_
        if above.any():
            floor = self.noise_psd_ if significant else 0.0
            extrapolated = self.model_(self.frequencies_all_[above]) + floor
            windows.append(
                np.log(self.psd_all_[above]) - self.log_bias_ - np.log(extrapolated)
            )
        drops = [
            float(np.mean(window))
            for window in windows
            if window.size >= 3
            and np.mean(window)
            < -max(_ROLLOFF_DROP, _ROLLOFF_SIGMAS * math.sqrt(variance / window.size))
        ]
        return min(drops) if drops else None

    def intervals(self, level: float = CONFIDENCE_LEVEL) -> dict[str, tuple[float, float]]:
        """Normal-theory confidence intervals ``value -/+ z * std_error`` of ``f0, A0, a, b``.

        Coverage of the 95 % intervals over seeded twins (eta of the paper's PSD plus white
        noise of 30, 60 and 120 N m on 7 kN m): 0.90-0.95 (module notes, "Standard errors").
        """
        self._check_fitted()
        if not 0.0 < level < 1.0:
            raise DataError(f"confidence level must lie in (0, 1), got {level}")
        z = float(scipy.special.ndtri(0.5 + 0.5 * level))
        return {
            name: (value - z * self.std_errors_[name], value + z * self.std_errors_[name])
            for name, value in self.params_.items()
        }

    def _check_fitted(self) -> None:
        if not hasattr(self, "params_"):
            raise FitError("this PSDFit is not fitted yet; call fit or fit_series first")

    def summary(self) -> dict[str, Any]:
        """Plain-value summary of the fit (for JSON and parameter-file metadata).

        ``parameters`` and ``std_errors`` describe the eta part only (what simulations use);
        ``noise`` the white floor: ``psd_per_hz`` (``N``), ``psd_std_error``,
        ``at_lower_bound`` (no floor detected), ``std_eta`` (white-noise standard deviation
        in eta units), ``std_Nm`` (the same in N m; None without a torque level),
        ``torque_level_Nm`` and ``used_fraction``.
        """
        self._check_fitted()
        return {
            "model": "paper",
            "parameters": dict(self.params_),
            "std_errors": dict(self.std_errors_),
            "confidence_intervals_95": {
                name: list(bounds) for name, bounds in self.intervals(CONFIDENCE_LEVEL).items()
            },
            "band_hz": list(self.band_),
            "band_note": self.band_note_,
            "warnings": list(self.warnings_),
            "r2_loglog": self.r2_loglog_,
            "rmse_loglog": self.rmse_loglog_,
            "ipopt_status": self.ipopt_status_,
            "noise": {
                "fitted": bool(self.noise),
                "psd_per_hz": self.noise_psd_,
                "psd_std_error": self.noise_psd_std_error_,
                "at_lower_bound": bool(self.noise_at_bound_),
                "std_eta": self.noise_std_,
                "std_Nm": self.noise_std_Nm_,
                "torque_level_Nm": self.torque_level_Nm_,
                "used_fraction": self.used_fraction_,
            },
        }


def _continuous_model(A0: float, a: float, b: float) -> PaperPSD:  # noqa: N803
    """Eq. (15) with f0 from continuity, f0 held inside its bounds (it is constrained there;
    only round-off can put it a hair outside)."""
    bounds = PaperPSD.PARAMETERS["f0"]
    log_f0 = float(np.clip((A0 - b) / a, math.log(bounds.lower), math.log(bounds.upper)))
    # Clipped again after exp: exp(log(bound)) can miss the bound by one ulp.
    f0 = min(max(math.exp(log_f0), bounds.lower), bounds.upper)
    return PaperPSD(f0=f0, A0=A0, a=a, b=b)


def _torque_level(torque_law: float | ArrayLike, used: NDArray[np.bool_]) -> float:
    """``1 / sqrt(mean(T**-2))`` over the used samples: the noise in eta is ``e / T_law``."""
    torque = np.asarray(torque_law, dtype=np.float64)
    if torque.ndim == 0:
        torque = np.full(used.size, float(torque))
    if torque.shape != used.shape:
        raise DataError(
            f"torque_law has shape {torque.shape}, eta {used.shape}; give the law's torque on "
            "the same samples or one typical value"
        )
    values = torque[used]
    if not np.all(np.isfinite(values)) or np.any(values == 0.0):
        raise DataError("torque_law must be finite and non-zero on the valid samples")
    return float(1.0 / math.sqrt(np.mean(values**-2.0)))


def _banded_product(matrix: NDArray[np.float64], correlation: Sequence[float]) -> NDArray:
    """``M' R M`` for the banded Toeplitz correlation ``R`` without forming ``R``."""
    product = matrix.T @ matrix * float(correlation[0] if correlation else 1.0)
    for offset, rho in enumerate(correlation[1:], start=1):
        if offset >= matrix.shape[0]:
            break
        cross = matrix[:-offset].T @ matrix[offset:]
        product = product + rho * (cross + cross.T)
    return product
