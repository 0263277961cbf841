"""The residual budget: how much of the residual the noise model does not explain, and where.

The relative residual ``rho = (T - T_law) / T_law`` of a model with nothing missing is eta plus
the white torque noise seen through the law (:class:`~drillid.diagnose.discovery.noise.
NoiseModel`). The budget compares the record's ``rho`` with ``rho`` of surrogate residuals
drawn from the noise model on the same grid, with the same gaps bridged the same way, so that
everything the estimate does to the record (Welch's window, the bridging of stick phases) is
done to the null as well:

Unexplained fraction
    ``1 - E[V_null] / V`` with ``V`` the variance of ``rho`` from the record's lowest frequency
    ``1 / T`` up to ``min(5 Hz, 0.1 Nyquist)`` (:func:`total_band`: the PSD fit's upper edge;
    the slow part counts, where a trend or a step lives) and ``V_null`` the same for each
    surrogate; both from the periodogram of the whole record (Parseval). Its 95 % interval is
    ``1 - q(V_null) / V`` at the surrogates' 97.5 % and 2.5 % quantiles: the spread a record
    of this length has by chance (and, when the PSD was fitted, the spread of its parameters,
    which the surrogates draw from their standard errors). The excess is significant when
    fewer than ``level`` of the surrogates reach ``V``. When the whole interval is below zero
    (and no band exceeds) the noise model makes more than the residual has: it is *overstated*
    (:attr:`ResidualBudget.overstated`), fitted poorly to this record, and cannot vouch for it.
Bands
    A band from ``1 / T`` to :data:`MIN_BAND_BINS` ``/ T`` (the slow part: trends and steps),
    then octaves up to 0.4 Nyquist: the record's periodogram power in each
    against the surrogates'. A band *exceeds* the model when its power's p-value (from the
    surrogates' log band power, close to normal) is below ``level / n_bands`` (Bonferroni over
    bands) and it is at least :data:`MIN_BAND_RATIO` times their mean. Only excess is flagged:
    a record smoothed before it was written has less power than white noise at high
    frequencies, which is the sensor's filter, not physics.

Where the noise model was fitted to the same residual (``drillid diagnose`` without a
parameter file), it takes up whatever excess Eq. (15) can follow; what remains is what the
fluctuation's shape cannot be. The discovery therefore fits it to the residual *with its
findings removed* (:mod:`drillid.diagnose.discovery.discover`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drillid.diagnose.discovery.noise import NoiseModel, bridge
from drillid.diagnose.discovery.variables import RecordVariables

logger = logging.getLogger(__name__)

__all__ = ["DEFAULT_SURROGATES", "MIN_BAND_RATIO", "ResidualBudget", "SpectralBand",
           "residual_budget", "total_band"]

#: Surrogate residuals drawn for the budget (the smallest p-value is 1 / (n + 1)).
DEFAULT_SURROGATES = 199
#: A band exceeds the model only with at least this ratio of power (an effect size, so that a
#: long record does not flag a few per cent).
MIN_BAND_RATIO = 1.5
#: Highest band edge as a fraction of the Nyquist frequency.
TOP_BAND_FRACTION = 0.4
#: Periodogram bins of the lowest band (from 1 / T to MIN_BAND_BINS / T).
MIN_BAND_BINS = 16
#: The unexplained fraction counts as an excess only from this size on (with its p-value): a
#: law fitted to a noisy record leaves a few per cent of misfit that no missing effect makes.
MIN_UNEXPLAINED = 0.10


@dataclass
class SpectralBand:
    """One octave band of the relative residual's spectrum against the noise model's.

    Attributes
    ----------
    low_hz, high_hz
        The band.
    observed, expected
        Power of the relative residual in the band (record; mean of the surrogates) [1].
    ratio
        ``observed / expected``.
    p_value
        Fraction of surrogates with at least the record's power (with the +1 rule).
    exceeds
        The band exceeds the model (module docstring).
    """

    low_hz: float
    high_hz: float
    observed: float
    expected: float
    ratio: float
    p_value: float
    exceeds: bool

    def to_dict(self) -> dict[str, Any]:
        return {"low_hz": self.low_hz, "high_hz": self.high_hz, "observed": self.observed,
                "expected": self.expected, "ratio": self.ratio, "p_value": self.p_value,
                "exceeds": self.exceeds}


@dataclass
class ResidualBudget:
    """The residual against the noise model (module docstring).

    Attributes
    ----------
    unexplained_fraction
        ``1 - E[V_null] / V`` (negative when the record has less variance than the model).
    interval
        Its 95 % interval from the surrogates.
    p_value
        Fraction of surrogates whose variance reaches the record's.
    excess
        The unexplained fraction is significant (``p_value <= level``) and at least
        :data:`MIN_UNEXPLAINED`, or a band exceeds.
    observed_variance, expected_variance
        ``V`` and ``E[V_null]`` over :attr:`band_hz`.
    band_hz
        The band of the unexplained fraction.
    bands
        The octave bands, lowest first.
    noise
        The noise model.
    frequencies, observed_psd, expected_psd
        The Welch estimate of the record's relative residual and the mean of (up to 40 of) the
        surrogates' (for the figure).
    n_surrogates, level
    """

    unexplained_fraction: float
    interval: tuple[float, float]
    p_value: float
    excess: bool
    observed_variance: float
    expected_variance: float
    band_hz: tuple[float, float]
    bands: list[SpectralBand]
    noise: NoiseModel
    frequencies: np.ndarray = field(repr=False)
    observed_psd: np.ndarray = field(repr=False)
    expected_psd: np.ndarray = field(repr=False)
    n_surrogates: int = DEFAULT_SURROGATES
    level: float = 0.05
    #: Whether :meth:`sentence` names the command that looks for the missing term (not inside
    #: that command's own output).
    suggest: bool = True

    @property
    def overstated(self) -> bool:
        """The noise model makes more variance than the residual has, beyond chance (the 95 %
        interval of the unexplained fraction below zero) and no band exceeds: a noise model
        fitted poorly to this record (on the real lab record its white floor came out at three
        times the residual's RMS). It then cannot vouch for the residual, and "explained" would
        be the wrong word."""
        return not self.excess and self.interval[1] < 0.0

    @property
    def exceeding_bands(self) -> list[SpectralBand]:
        return [band for band in self.bands if band.exceeds]

    def sentence(self, suggest: bool | None = None) -> str:
        """One sentence for ``compare`` and ``diagnose``: what the budget says (``suggest``,
        default :attr:`suggest`, names the command that looks for the missing term)."""
        suggest = self.suggest if suggest is None else suggest
        low, high = self.interval
        share = (f"{self.unexplained_fraction:.0%} of the residual's variance "
                 f"({self.band_hz[0]:.2g}-{self.band_hz[1]:.2g} Hz; 95 % interval "
                 f"{low:.0%} to {high:.0%})")
        bands = self.exceeding_bands
        where = ("; the residual's spectrum exceeds the noise model's in "
                 + ", ".join(f"{b.low_hz:.2g}-{b.high_hz:.2g} Hz ({b.ratio:.2g} times)"
                             for b in bands)) if bands else ""
        look = (", so look for what the residual depends on (drillid diagnose --discover)"
                if suggest else "")
        if self.excess and low <= 0.0:
            # Only bands exceed: the total is within chance, and "does not explain -7 %" would
            # read as nonsense (the demo's refitted model printed it).
            return (f"the noise model (eta and the sensor noise) accounts for the residual's "
                    f"total variance (unexplained {share}), but not for its spectrum{where}: "
                    f"the model misses structure{look}")
        if self.excess:
            return (f"the noise model (eta and the sensor noise) does not explain {share}"
                    f"{where}: the model misses structure{look}")
        if self.overstated:
            ratio = self.expected_variance / self.observed_variance
            return (f"the noise model (eta and the sensor noise) makes {ratio:.2g} times the "
                    f"residual's variance (unexplained {share}): it overstates the noise on "
                    "this record (see its PSD and white floor against the residual's in the "
                    "budget figure), so it cannot tell whether the model misses structure; the "
                    "dependence search" + (" (drillid diagnose --discover)" if suggest else "")
                    + " judges the speed, angle and channel variables against the record's own "
                    "residual instead, the trends and steps in time and depth against this "
                    "noise model")
        return (f"the noise model (eta and the sensor noise) explains the residual: unexplained "
                f"{share}, within chance (p = {self.p_value:.2g})")

    def to_dict(self) -> dict[str, Any]:
        return {
            "unexplained_fraction": self.unexplained_fraction,
            "interval": list(self.interval),
            "p_value": self.p_value,
            "excess": self.excess,
            "overstated": self.overstated,
            "observed_variance": self.observed_variance,
            "expected_variance": self.expected_variance,
            "band_hz": list(self.band_hz),
            "bands": [band.to_dict() for band in self.bands],
            "exceeding_bands": [[b.low_hz, b.high_hz] for b in self.exceeding_bands],
            "noise_model": self.noise.to_dict(),
            "n_surrogates": self.n_surrogates,
            "level": self.level,
            "sentence": self.sentence(),
        }


def total_band(sample_rate_hz: float, duration_s: float) -> tuple[float, float]:
    """The band of the unexplained fraction: from the record's lowest frequency ``1 / T`` to
    the PSD fit's default upper edge ``min(5 Hz, 0.1 Nyquist)`` (module docstring)."""
    from drillid.identify.psdfit import DEFAULT_F_MAX

    return 1.0 / duration_s, float(min(DEFAULT_F_MAX, 0.1 * 0.5 * sample_rate_hz))


def _periodogram(series: np.ndarray) -> np.ndarray:
    """One-sided periodogram of the rows of ``series`` (mean removed), scaled so that the sum
    over the bins from 1 to N/2 is the variance (Parseval)."""
    values = np.atleast_2d(series)
    centred = values - values.mean(axis=-1, keepdims=True)
    n = centred.shape[-1]
    spectrum = np.abs(np.fft.rfft(centred, axis=-1)) ** 2 / n**2
    spectrum[..., 1:] *= 2.0
    if n % 2 == 0:
        spectrum[..., -1] /= 2.0
    return spectrum


def _band_edges(low: float, top: float) -> list[float]:
    # The lowest band spans MIN_BAND_BINS periodogram bins (a band of one or two bins is a
    # chi-square of two or four degrees of freedom: too noisy to test); octaves above it.
    edges = [low, low * MIN_BAND_BINS]
    while edges[-1] * 2.0 < top:
        edges.append(edges[-1] * 2.0)
    edges.append(top)
    return edges


def residual_budget(variables: RecordVariables, noise: NoiseModel,
                    n_surrogates: int = DEFAULT_SURROGATES, seed: int = 0,
                    level: float = 0.05) -> ResidualBudget:
    """The budget of ``variables``' residual against ``noise`` (module docstring)."""
    from scipy.stats import norm

    from drillid.identify.spectrum import welch_psd

    rate = variables.sample_rate_hz
    used = variables.full_used
    model = np.where(np.isfinite(variables.full_model), variables.full_model, np.nan)
    filled_model = bridge(model, np.isfinite(model))
    relative = bridge(variables.full_residual / filled_model, used)
    n = relative.size
    duration = n / rate
    surrogate_residuals = noise.surrogates(filled_model, rate, n_surrogates, seed=seed)
    null_series = np.stack([bridge(surrogate_residuals[j] / filled_model, used)
                            for j in range(n_surrogates)])
    observed_bins = _periodogram(relative)[0]
    null_bins = _periodogram(null_series)
    frequencies = np.fft.rfftfreq(n, 1.0 / rate)
    low, high = total_band(rate, duration)

    def power(bins: np.ndarray, band_low: float, band_high: float) -> np.ndarray:
        inside = (frequencies >= band_low * (1 - 1e-9)) & (frequencies < band_high)
        return np.sum(bins[..., inside], axis=-1)

    observed_variance = float(power(observed_bins, low, high))
    null_variance = power(null_bins, low, high)
    expected = float(np.mean(null_variance))
    unexplained = 1.0 - expected / observed_variance
    interval = (1.0 - float(np.quantile(null_variance, 0.975)) / observed_variance,
                1.0 - float(np.quantile(null_variance, 0.025)) / observed_variance)
    p_value = float((1 + np.sum(null_variance >= observed_variance)) / (1 + n_surrogates))
    edges = _band_edges(low, TOP_BAND_FRACTION * 0.5 * rate)
    n_bands = len(edges) - 1
    bands = []
    for band_low, band_high in zip(edges[:-1], edges[1:], strict=True):
        observed_power = float(power(observed_bins, band_low, band_high))
        null_power = power(null_bins, band_low, band_high)
        mean = float(np.mean(null_power))
        # The band power of the surrogates is close to log-normal: its p-value comes from their
        # mean and spread in log, so that a Bonferroni level over many bands is reachable with
        # a few hundred surrogates.
        logs = np.log(np.maximum(null_power, 1e-300))
        spread = float(np.std(logs, ddof=1))
        z = ((math.log(max(observed_power, 1e-300)) - float(np.mean(logs))) / spread
             if spread > 0 else math.inf)
        p = float(norm.sf(z))
        ratio = observed_power / mean if mean > 0 else math.inf
        bands.append(SpectralBand(band_low, band_high, observed_power, mean, ratio, p,
                                  bool(p <= level / n_bands and ratio >= MIN_BAND_RATIO)))
    excess = bool((p_value <= level and unexplained >= MIN_UNEXPLAINED)
                  or any(band.exceeds for band in bands))
    estimate = welch_psd(relative, rate)
    null_psd = np.mean([welch_psd(null_series[j], rate).psd
                        for j in range(min(n_surrogates, 40))], axis=0)
    logger.info("residual budget: unexplained %.3g (%.3g to %.3g), p = %.3g, %d of %d bands "
                "exceed", unexplained, *interval, p_value, sum(b.exceeds for b in bands),
                n_bands)
    return ResidualBudget(
        unexplained_fraction=float(unexplained), interval=interval, p_value=p_value,
        excess=excess, observed_variance=observed_variance, expected_variance=expected,
        band_hz=(low, high), bands=bands, noise=noise, frequencies=estimate.frequencies,
        observed_psd=estimate.psd, expected_psd=null_psd, n_surrogates=n_surrogates,
        level=level,
    )
