"""The noise model a residual is judged against, and records drawn from it.

A law fitted to a record leaves a residual ``T - T_law``. With nothing missing from the model it
is what the paper's fluctuation and the sensor make: ``eta(t) T_law(t)`` with ``eta`` of the PSD
of Eq. (15), plus white torque noise. :class:`NoiseModel` holds those two (eta's PSD, the white
noise's standard deviation in N m at the record's rate) and draws *surrogate residuals* from
them on the record's own grid (:meth:`NoiseModel.surrogates`): the same samples, the same model
torque, the same gaps. Every statistic of the discovery is compared with the same statistic on
surrogates (the budget) or on the record's own residual shifted in time (the dependence tests).

Where the model comes from:

* :meth:`NoiseModel.fit` fits it to a residual with :class:`drillid.identify.psdfit.PSDFit`
  (Eq. 15 plus a white floor), as ``drillid calibrate`` does;
* :meth:`NoiseModel.from_parameters` takes a parameter file's PSD and its recorded torque
  noise (``torque_noise_Nm`` in the metadata of a calibration), else a noise level estimated
  from the residual's high-frequency content.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drillid.errors import DataError, FitError
from drillid.model.psd import PaperPSD, PSDModel

logger = logging.getLogger(__name__)

__all__ = ["NoiseModel", "bridge"]


def bridge(values: np.ndarray, used: np.ndarray) -> np.ndarray:
    """``values`` on the used samples, linearly interpolated across the others (a series the
    Welch estimate can read; the same bridging is applied to the record and its surrogates)."""
    values = np.asarray(values, dtype=float)
    used = np.asarray(used, dtype=bool) & np.isfinite(values)
    if used.sum() < 2:
        raise DataError("fewer than two usable samples: nothing to estimate a spectrum from")
    index = np.arange(values.size)
    return np.interp(index, index[used], values[used])


@dataclass
class NoiseModel:
    """eta's PSD and the white torque noise, the residual a model with nothing missing leaves.

    Attributes
    ----------
    psd
        One-sided PSD of eta [1/Hz] (:class:`~drillid.model.psd.PaperPSD`).
    torque_noise_Nm
        Standard deviation of the white torque noise at the record's sample rate [N m].
    source
        Where the model comes from, in words (for reports).
    psd_std_errors
        Standard errors of the PSD's parameters (``A0``, ``a``, ``b``), when fitted: the
        surrogates draw the parameters from them, so the budget's interval counts the
        uncertainty of the noise model too.
    """

    psd: PSDModel
    torque_noise_Nm: float
    source: str = ""
    psd_std_errors: dict[str, float] = field(default_factory=dict)

    # ------------------------------------------------------------------ making one
    @classmethod
    def fit(cls, residual: np.ndarray, model_torque: np.ndarray, used: np.ndarray,
            sample_rate_hz: float, source: str = "fitted to the residual") -> NoiseModel:
        """Fit Eq. (15) plus a white floor to the relative residual (as drillid calibrate).

        Raises
        ------
        FitError
            When the PSD cannot be fitted (too short a record, a constant residual).
        """
        from drillid.identify.psdfit import PSDFit, nyquist_fraction_for

        relative = _relative(residual, model_torque, used)
        torque = np.asarray(residual, dtype=float) + np.asarray(model_torque, dtype=float)
        fraction = nyquist_fraction_for(torque[np.asarray(used, dtype=bool) & np.isfinite(torque)])
        try:
            fit = PSDFit(nyquist_fraction=fraction).fit_series(relative, sample_rate_hz,
                                                              valid=used,
                                                              torque_law=model_torque)
        except DataError as error:
            raise FitError(f"the noise model could not be fitted: {error}") from error
        noise = fit.noise_std_Nm_ if fit.noise_std_Nm_ is not None else 0.0
        errors = {name: float(fit.std_errors_.get(name, math.nan)) for name in ("A0", "a", "b")}
        return cls(fit.model_, float(noise), f"{source} (Eq. 15 + white floor, PSD band "
                   f"{fit.band_[0]:.3g}-{fit.band_[1]:.3g} Hz)", errors)

    @classmethod
    def from_parameters(cls, psd: PSDModel | None, metadata: Mapping[str, Any],
                        residual: np.ndarray, model_torque: np.ndarray, used: np.ndarray,
                        sample_rate_hz: float) -> NoiseModel:
        """A parameter file's eta PSD and torque noise; either fitted here when missing.

        The torque noise is the file's ``torque_noise_Nm`` (written by ``drillid calibrate``)
        when present; otherwise the white level of the residual's own high frequencies
        (:func:`drillid.data.preprocess.white_noise_std`, each usable run on its own).
        """
        if psd is None:
            return cls.fit(residual, model_torque, used, sample_rate_hz,
                           "fitted to the residual (the parameter file has no [psd])")
        noise = metadata.get("torque_noise_Nm")
        if isinstance(noise, int | float) and math.isfinite(noise) and noise >= 0:
            return cls(psd, float(noise), "the parameter file's PSD and torque noise")
        from drillid.data.preprocess import white_noise_std

        used = np.asarray(used, dtype=bool)
        runs = np.cumsum(np.concatenate([[0], np.diff(used.astype(np.int8)) != 0]))
        estimate = white_noise_std(np.asarray(residual, dtype=float)[used], runs[used])
        return cls(psd, float(estimate), "the parameter file's PSD; torque noise estimated from "
                   "the residual's sample-to-sample scatter")

    # ------------------------------------------------------------------ using one
    def relative_floor(self, model_torque: np.ndarray, used: np.ndarray,
                       sample_rate_hz: float) -> float:
        """The white noise as a floor of the relative residual's PSD [1/Hz, one-sided]."""
        torque = np.asarray(model_torque, dtype=float)[np.asarray(used, dtype=bool)]
        mean_inverse_square = float(np.mean(1.0 / torque**2))
        return 2.0 * self.torque_noise_Nm**2 * mean_inverse_square / sample_rate_hz

    def spectrum(self, frequencies: np.ndarray, model_torque: np.ndarray, used: np.ndarray,
                 sample_rate_hz: float) -> np.ndarray:
        """The relative residual's PSD the model predicts: eta's plus the white floor."""
        f = np.clip(np.asarray(frequencies, dtype=float), 1e-9, None)
        return np.asarray(self.psd(f), dtype=float) + self.relative_floor(
            model_torque, used, sample_rate_hz)

    def surrogates(self, model_torque: np.ndarray, sample_rate_hz: float, count: int,
                   seed: int = 0, vary_psd: bool = False) -> np.ndarray:
        """``count`` residuals [N m] the model makes on the record's grid, shape (count, n).

        Each is ``eta_j(t) T_law(t) + e_j(t)``: eta drawn from the PSD by the same FFT
        synthesis as the simulations' (:class:`drillid.model.gaussian.GaussianProcess`), the
        white noise at :attr:`torque_noise_Nm`. ``vary_psd`` also draws the PSD's parameters
        from their standard errors, independently (the fit gives no covariance, and
        independent draws of strongly correlated parameters make spectra the data exclude: off
        by default).
        """
        from drillid.model.gaussian import GaussianProcess

        torque = np.asarray(model_torque, dtype=float)
        n = torque.size
        dt = 1.0 / sample_rate_hz
        duration = (n - 1) * dt
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7919]))
        out = np.empty((count, n))
        # The grid's missing variance (above Nyquist, below the record's resolution) is what a
        # record of this length misses too: the warning is for simulations, not for nulls.
        gaussian_logger = logging.getLogger("drillid.model.gaussian")
        level = gaussian_logger.level
        gaussian_logger.setLevel(logging.ERROR)
        try:
            fixed = GaussianProcess(self.psd, dt=dt, duration=duration)
        finally:
            gaussian_logger.setLevel(level)
        for j in range(count):
            process = fixed
            if vary_psd and self.psd_std_errors and isinstance(self.psd, PaperPSD):
                gaussian_logger.setLevel(logging.ERROR)
                try:
                    process = GaussianProcess(self._drawn_psd(rng), dt=dt, duration=duration)
                finally:
                    gaussian_logger.setLevel(level)
            eta = process.sample(rng)[:n]
            out[j] = eta * torque + self.torque_noise_Nm * rng.standard_normal(n)
        return out

    def _drawn_psd(self, rng: np.random.Generator) -> PSDModel:
        values = dict(self.psd.values)
        for name in ("A0", "a", "b"):
            error = self.psd_std_errors.get(name, math.nan)
            if math.isfinite(error) and error > 0:
                bounds = PaperPSD.PARAMETERS[name]
                values[name] = float(np.clip(values[name] + error * rng.standard_normal(),
                                             bounds.lower, bounds.upper))
        # The break follows from continuity, as in the fit (f0 = exp((A0 - b) / a)).
        values["f0"] = float(np.clip(math.exp((values["A0"] - values["b"]) / values["a"]),
                                     PaperPSD.PARAMETERS["f0"].lower,
                                     PaperPSD.PARAMETERS["f0"].upper))
        return PaperPSD(**{k: values[k] for k in ("f0", "A0", "a", "b", "scale")
                           if k in values})

    def describe(self) -> str:
        values = self.psd.values
        std = math.sqrt(self.psd.variance())
        return (f"eta PSD f0 = {values['f0']:.3g} Hz, A0 = {values['A0']:.3g}, a = "
                f"{values['a']:.3g}, b = {values['b']:.3g} (std {std:.2%}), white torque "
                f"noise {self.torque_noise_Nm:.3g} N m; {self.source}")

    def to_dict(self) -> dict[str, Any]:
        return {"psd": dict(self.psd.values), "torque_noise_Nm": self.torque_noise_Nm,
                "eta_std": math.sqrt(self.psd.variance()), "source": self.source,
                "psd_std_errors": dict(self.psd_std_errors)}


def _relative(residual: np.ndarray, model_torque: np.ndarray, used: np.ndarray) -> np.ndarray:
    torque = np.asarray(model_torque, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.asarray(residual, dtype=float) / torque
    return np.where(np.asarray(used, dtype=bool) & np.isfinite(relative), relative, np.nan)
