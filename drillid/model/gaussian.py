"""Realizations of a centred stationary Gaussian process with a given PSD.

The generator is the FFT spectral representation (Shinozuka; Benaroya 2005, cited by the
paper): on a frequency grid ``f_k = k * df`` the process is a sum of harmonics whose Fourier
coefficients are independent complex Gaussians,

    eta(t) = sum_k  sqrt(S(f_k) df) * (A_k cos(2 pi f_k t) + B_k sin(2 pi f_k t)),

with ``A_k, B_k`` i.i.d. standard normal, so each harmonic contributes variance ``S(f_k) df``.
Gaussian coefficients (rather than random phases with fixed amplitudes) make every marginal
exactly Gaussian and make the sample variance of a realization fluctuate as it does for a real
Gaussian process. The DC coefficient is zero (the process is centred) and so is the Nyquist
coefficient (it has no sine part, and the PSDs of interest are negligible there).

The FFT grid is at least twice as long as the requested record and the record is the first
``N`` samples: the FFT output is periodic, and doubling the period keeps the wrap-around
correlation (between ``eta(t)`` and ``eta(t + period - tau)``) at lags longer than the record.

Seeding and Monte Carlo
-----------------------
A realization depends only on its seed. For a sweep over rotation speeds ``Omega`` with many
samples each, use :func:`realization_seed` ``(root_seed, omega_index, sample_index)``: every
(Omega, sample) pair gets its own :class:`numpy.random.SeedSequence` child, so results do not
depend on how the work is split among workers or in which order it runs.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Iterable

import numpy as np
import scipy.fft
from numpy.typing import NDArray

from drillid.errors import ConfigError
from drillid.model.psd import PSDModel

logger = logging.getLogger(__name__)

__all__ = ["DEFAULT_DT", "GaussianProcess", "SeedLike", "realization_seed"]

#: Default sampling step of eta [s]: 50 Hz, far above the paper's break frequency 0.27 Hz; the
#: simulator interpolates eta linearly between samples.
DEFAULT_DT = 0.02

SeedLike = int | np.random.SeedSequence | np.random.Generator

#: Relative shortfall of the discretized variance (power below df/2 and above Nyquist is not
#: represented) above which a warning is logged.
_VARIANCE_SHORTFALL_WARNING = 0.01


def realization_seed(root_seed: int, *indices: int) -> np.random.SeedSequence:
    """Seed of one realization of a Monte Carlo sweep.

    Returns ``SeedSequence(root_seed, spawn_key=indices)``, which is the same child that
    ``SeedSequence(root_seed).spawn(...)`` would produce at position ``indices`` (for instance
    ``realization_seed(s, i, j)`` is ``SeedSequence(s).spawn(i + 1)[i].spawn(j + 1)[j]``). Use
    ``(omega_index, sample_index)`` as indices: each realization's stream is then fixed by its
    position in the sweep alone, independent of the number of workers and of execution order.
    The order of the indices matters: ``(0, 3, 7)`` and ``(0, 7, 3)`` are different streams.
    """
    if isinstance(root_seed, bool) or not isinstance(root_seed, numbers.Integral):
        raise ConfigError(f"root_seed must be a non-negative int, got {root_seed!r}")
    if root_seed < 0:
        raise ConfigError(f"root_seed must be a non-negative int, got {root_seed}")
    for index in indices:
        if isinstance(index, bool) or not isinstance(index, numbers.Integral) or index < 0:
            raise ConfigError(f"realization indices must be non-negative ints, got {indices!r}")
    return np.random.SeedSequence(int(root_seed), spawn_key=tuple(int(i) for i in indices))


def _generator(seed: SeedLike) -> np.random.Generator:
    """A private Generator for ``seed``; never touches numpy's global state."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
        if seed < 0:
            raise ConfigError(f"seed must be a non-negative int, got {seed}")
        return np.random.default_rng(int(seed))
    raise ConfigError(
        f"seed must be an int, a numpy.random.SeedSequence or a numpy.random.Generator, got "
        f"{type(seed).__name__}; use realization_seed(root, i, j) for Monte Carlo sweeps"
    )


class GaussianProcess:
    """Generator of realizations of a centred stationary Gaussian process of PSD ``psd``.

    Parameters
    ----------
    psd
        One-sided PSD model in 1/Hz (see :mod:`drillid.model.psd`).
    dt
        Sampling step [s] of the realizations (default 0.02 s).
    duration
        Length [s] of a realization; samples are at ``t = k dt``, ``k = 0..N-1`` with
        ``N = ceil(duration / dt) + 1``.

    Attributes
    ----------
    n_samples
        ``N``.
    times
        The sample times ``k dt``.
    n_fft
        Length of the FFT grid (at least ``2 N``); the frequency step is ``1 / (n_fft dt)``.
    frequencies
        Frequencies of the harmonics actually used (DC and Nyquist excluded).
    """

    def __init__(self, psd: PSDModel, dt: float = DEFAULT_DT, duration: float = 100.0) -> None:
        if not isinstance(psd, PSDModel):
            raise ConfigError(
                f"psd must be a drillid PSDModel (e.g. PaperPSD()), got {type(psd).__name__}"
            )
        for label, value in (("dt", dt), ("duration", duration)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(f"{label} must be a number of seconds, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"{label} must be a finite positive number of seconds, got {value}"
                )
        self.psd = psd
        self.dt = float(dt)
        self.duration = float(duration)
        # The tolerance keeps ceil(10 / 0.02) at 500 despite round-off in the division.
        self.n_samples = int(math.ceil(self.duration / self.dt - 1e-9)) + 1
        self.n_fft = int(scipy.fft.next_fast_len(2 * self.n_samples, real=True))
        self.frequency_step = 1.0 / (self.n_fft * self.dt)
        n_bins = self.n_fft // 2 + 1
        last = n_bins - 1 if self.n_fft % 2 == 0 else n_bins  # drop the Nyquist bin if present
        self._bins = np.arange(1, last)
        self.frequencies = self._bins * self.frequency_step
        # Standard deviation of the real and imaginary parts of each Fourier coefficient,
        # including the irfft normalization (x_j = (1/M)(X_0 + 2 Re sum_k X_k e^{...})).
        spectrum = np.asarray(psd(self.frequencies), dtype=np.float64)
        self._amplitudes = 0.5 * self.n_fft * np.sqrt(spectrum * self.frequency_step)
        self._n_bins = n_bins
        self._check_discretization()

    @property
    def times(self) -> NDArray[np.float64]:
        return np.arange(self.n_samples) * self.dt

    def discrete_variance(self) -> float:
        """Exact variance of the generated process, ``sum_k S(f_k) df``."""
        return float(np.sum(self.psd(self.frequencies)) * self.frequency_step)

    def _check_discretization(self) -> None:
        try:
            target = self.psd.variance()
        except ConfigError:
            return  # infinite-variance model: only its band-limited version is generated
        shortfall = 1.0 - self.discrete_variance() / target
        if abs(shortfall) > _VARIANCE_SHORTFALL_WARNING:
            logger.warning(
                "eta grid dt=%g s, duration=%g s represents %.1f %% less variance than the PSD "
                "(power above Nyquist %.3g Hz or below the frequency step %.3g Hz is lost); "
                "decrease dt or increase duration",
                self.dt,
                self.duration,
                100.0 * shortfall,
                0.5 / self.dt,
                self.frequency_step,
            )

    def sample(self, seed: SeedLike) -> NDArray[np.float64]:
        """One realization of ``eta`` on :attr:`times` (float64, length ``n_samples``).

        The same ``int`` or ``SeedSequence`` gives the same array bit for bit; a ``Generator``
        is used (and advanced) as given.
        """
        rng = _generator(seed)
        # One (n, 2) draw in a fixed order: real parts then imaginary parts per bin. Scaled in
        # place and read as complex numbers (a row's two doubles are one complex128), which
        # gives the products a n_re + i a n_im without temporaries; the bins are 1..n.
        normal = rng.standard_normal((self._bins.size, 2))
        normal *= self._amplitudes[:, np.newaxis]
        coefficients = np.zeros(self._n_bins, dtype=np.complex128)
        coefficients[1 : 1 + self._bins.size] = normal.view(np.complex128)[:, 0]
        record = scipy.fft.irfft(coefficients, n=self.n_fft, overwrite_x=True)
        return np.ascontiguousarray(record[: self.n_samples], dtype=np.float64)

    def sample_many(self, seeds: Iterable[SeedLike]) -> NDArray[np.float64]:
        """Realizations for each seed, stacked as an array of shape ``(len(seeds), N)``."""
        rows = [self.sample(seed) for seed in seeds]
        if not rows:
            return np.empty((0, self.n_samples))
        return np.stack(rows)

    def __repr__(self) -> str:
        return (
            f"GaussianProcess({self.psd!r}, dt={self.dt}, duration={self.duration}, "
            f"n_samples={self.n_samples})"
        )
