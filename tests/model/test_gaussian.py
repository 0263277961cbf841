"""Statistical tests of the spectral-representation Gaussian generator (fixed seeds)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, signal, special, stats

from drillid.errors import ConfigError
from drillid.model.gaussian import DEFAULT_DT, GaussianProcess, realization_seed
from drillid.model.psd import BandLimitedWhitePSD, PaperPSD

PAPER = PaperPSD()


def integral_of_squared_psd(model: PaperPSD) -> float:
    """int_0^inf S(f)^2 df, which sets the sampling scatter of second moments.

    For a record of length T: var(sample variance) = (1/T) int S^2 df and
    var(sample cross-correlation of two independent records) = int S^2 df / (2 T sigma^4),
    so N_eff = 2 T sigma^4 / int S^2 df effectively independent samples.
    """
    parts = [(0.0, model.f0), (model.f0, np.inf)]
    return sum(
        integrate.quad(lambda f: float(model(f)) ** 2, lo, hi, limit=200)[0] for lo, hi in parts
    )


def test_grid_and_dtype() -> None:
    process = GaussianProcess(PAPER, dt=0.02, duration=10.0)
    eta = process.sample(0)
    assert process.n_samples == 501  # ceil(10 / 0.02) + 1 despite round-off
    assert eta.shape == (501,) and eta.dtype == np.float64
    np.testing.assert_allclose(process.times[[0, -1]], [0.0, 10.0])
    assert GaussianProcess(PAPER, dt=0.03, duration=1.0).n_samples == 35  # ceil(33.3) + 1
    assert DEFAULT_DT == 0.02


def test_same_seed_reproduces_bit_for_bit() -> None:
    first = GaussianProcess(PAPER, duration=50.0)
    second = GaussianProcess(PaperPSD(), duration=50.0)
    np.testing.assert_array_equal(first.sample(42), second.sample(42))
    seed = realization_seed(7, 1, 2)
    np.testing.assert_array_equal(first.sample(seed), second.sample(realization_seed(7, 1, 2)))
    np.testing.assert_array_equal(
        first.sample(np.random.default_rng(5)), second.sample(np.random.default_rng(5))
    )
    # The generator must not depend on (or disturb) numpy's global state.
    saved = np.random.get_state()  # noqa: NPY002
    try:
        np.random.seed(0)  # noqa: NPY002
        again = first.sample(42)
        np.random.seed(1)  # noqa: NPY002
        np.testing.assert_array_equal(again, first.sample(42))
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    assert not np.array_equal(first.sample(42), first.sample(43))
    stacked = first.sample_many([42, seed])
    np.testing.assert_array_equal(stacked[1], first.sample(seed))


def test_variance_mean_and_its_scatter_match_the_psd() -> None:
    duration, count = 500.0, 64
    process = GaussianProcess(PAPER, dt=0.05, duration=duration)
    samples = process.sample_many(realization_seed(2024, i) for i in range(count))
    sigma2 = PAPER.variance()
    integral = integral_of_squared_psd(PAPER)
    # Mean square of each (centred) record; the scatter of the mean square over one record
    # is sqrt(int S^2 df / T).
    per_record = np.mean(samples**2, axis=1)
    scatter = math.sqrt(integral / duration)
    discretization = abs(process.discrete_variance() - sigma2)  # power below df/2 is absent
    assert discretization < 0.01 * sigma2
    assert abs(per_record.mean() - sigma2) < 4.0 * scatter / math.sqrt(count) + discretization
    # Gaussian Fourier coefficients make the record variance fluctuate as theory says; the
    # sample std of 64 values is good to ~12 %, so 35 % is a ~3-sigma band.
    assert per_record.std(ddof=1) == pytest.approx(scatter, rel=0.35)
    # Centred: var(record mean) ~ S(0) / (2 T).
    mean_scatter = math.sqrt(float(PAPER(0.0)) / (2.0 * duration * count))
    assert abs(samples.mean()) < 4.0 * mean_scatter


def test_welch_psd_matches_model_in_band() -> None:
    duration, count, dt = 2000.0, 64, 0.05  # 20 Hz: Nyquist 10 Hz is above the 5 Hz band
    rate = 1.0 / dt
    process = GaussianProcess(PAPER, dt=dt, duration=duration)
    samples = process.sample_many(realization_seed(99, i) for i in range(count))
    segment = 100.0  # df = 0.01 Hz; no detrending (eta is centred), so bin 2 = 0.02 Hz is fine
    frequencies, psd = signal.welch(
        samples, fs=rate, nperseg=int(segment * rate), detrend=False, axis=-1
    )
    average = psd.mean(axis=0)
    n_segments = count * (2 * duration / segment - 1)
    dof = 2.0 * n_segments / 1.056  # Hann, 50 % overlap (Welch 1967)
    bin_variance = float(special.polygamma(1, dof / 2.0))  # var of log(chi2_nu / nu)
    edges = np.geomspace(0.02, 5.0, 7)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (frequencies >= lo) & (frequencies < hi)
        error = np.mean(np.log(average[inside] / PAPER(frequencies[inside])))
        # Adjacent Hann bins have power correlation 4/9: variance of a band mean of n bins
        # ~ bin_variance (1 + 2 * 4/9) / n.
        sigma = math.sqrt(bin_variance * (1.0 + 8.0 / 9.0) / inside.sum())
        assert abs(error) < max(0.03, 4.0 * sigma), (lo, hi, error, sigma)
    above = (frequencies >= 0.1) & (frequencies <= 5.0)
    assert abs(np.mean(np.log(average[above] / PAPER(frequencies[above])))) < 0.02


def test_marginal_is_gaussian() -> None:
    process = GaussianProcess(PAPER, dt=DEFAULT_DT, duration=20.0)
    samples = process.sample_many(realization_seed(5, i) for i in range(400))
    # One value every 4 s (> the correlation time 1/f0 ~ 4 s) from independent records.
    thinned = samples[:, :: int(4.0 / DEFAULT_DT)].ravel()
    standardized = thinned / math.sqrt(process.discrete_variance())
    assert stats.kstest(standardized, "norm").pvalue > 0.01
    # The same test must reject a visibly non-Gaussian marginal (uniform of equal variance).
    uniform = np.random.default_rng(0).uniform(-math.sqrt(3), math.sqrt(3), thinned.size)
    assert stats.kstest(uniform, "norm").pvalue < 0.01


def test_independent_seeds_are_uncorrelated() -> None:
    duration = 2000.0
    process = GaussianProcess(PAPER, dt=0.05, duration=duration)
    n_effective = 2.0 * duration * PAPER.variance() ** 2 / integral_of_squared_psd(PAPER)
    records = process.sample_many(realization_seed(11, i) for i in range(12))
    correlation = np.corrcoef(records)
    off_diagonal = correlation[np.triu_indices(12, k=1)]
    assert np.max(np.abs(off_diagonal)) < 4.0 / math.sqrt(n_effective)
    # Their spread matches 1/sqrt(N_eff) (66 pairs: sample rms good to ~ +-17 %).
    assert np.sqrt(np.mean(off_diagonal**2)) == pytest.approx(1.0 / math.sqrt(n_effective), rel=0.5)


def test_realization_seed_is_stable_and_ordered() -> None:
    seed = realization_seed(0, 3, 7)
    assert seed.spawn_key == (3, 7) and seed.entropy == 0
    np.testing.assert_array_equal(
        seed.generate_state(4), realization_seed(0, 3, 7).generate_state(4)
    )
    # Same child as numpy's own spawning tree, so it does not depend on who spawns it.
    spawned = np.random.SeedSequence(0).spawn(4)[3].spawn(8)[7]
    np.testing.assert_array_equal(seed.generate_state(4), spawned.generate_state(4))
    assert not np.array_equal(seed.generate_state(4), realization_seed(0, 7, 3).generate_state(4))


def test_band_limited_white_variance() -> None:
    model = BandLimitedWhitePSD(level=1e-3, f_cut=2.0)
    process = GaussianProcess(model, dt=0.1, duration=5000.0)
    eta = process.sample(3)
    # White band: int S^2 df = level^2 f_cut.
    scatter = math.sqrt(model.level**2 * model.f_cut / 5000.0)
    assert abs(np.mean(eta**2) - model.variance()) < 4.0 * scatter


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, "dt must be"),
        ({"dt": math.nan}, "dt must be"),
        ({"duration": -1.0}, "duration must be"),
    ],
)
def test_invalid_grid(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        GaussianProcess(PAPER, **kwargs)


def test_invalid_seed() -> None:
    process = GaussianProcess(PAPER, duration=1.0)
    with pytest.raises(ConfigError, match="seed"):
        process.sample(1.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="seed"):
        process.sample(-3)
    with pytest.raises(ConfigError, match="indices"):
        realization_seed(0, -1)


def test_coarse_grid_warns(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level("WARNING", logger="drillid.model.gaussian"):
        GaussianProcess(PAPER, dt=0.02, duration=2.0)  # df = 0.25 Hz loses the flat part
    assert "less variance" in caplog.text
