"""Response metrics on signals whose answers are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from drillid.errors import ConfigError
from drillid.simulate.metrics import analyse, severity

STICKS = (1.34, 2.53, 2.48)  # the paper's 3-cycle values, used as a test pattern
SLIPS = (5.4, 6.28, 6.41)
PEAK = 25.0
THRESHOLD = 0.05


def three_cycle_signal(repeats: int = 12, rate: float = 50.0):
    """Stick at 0, then a half-sine slip of amplitude PEAK, with the 3-cycle pattern, on one
    uniform time grid."""
    starts, sticks, slips = [], [], []
    t0 = 0.0
    for _ in range(repeats):
        for stick, slip in zip(STICKS, SLIPS, strict=True):
            starts.append(t0)
            sticks.append(stick)
            slips.append(slip)
            t0 += stick + slip
    time = np.arange(0.0, t0, 1 / rate)
    k = np.searchsorted(starts, time, side="right") - 1
    local = time - np.asarray(starts)[k] - np.asarray(sticks)[k]
    slip = np.asarray(slips)[k]
    speed = np.where(local > 0, PEAK * np.sin(np.pi * np.clip(local, 0, None) / slip), 0.0)
    speed = np.where(local < slip, speed, 0.0)
    return time, speed


def test_three_cycle_regime_and_durations():
    # 1 kHz: the slip onset is a kink, which linear interpolation of the crossing resolves to
    # a fraction of a sample.
    time, speed = three_cycle_signal(rate=1000.0)
    metrics = analyse(time, speed, omega=12.6, stick_threshold=THRESHOLD)
    assert metrics.regime == 3
    assert metrics.gamma == pytest.approx(PEAK / (2 * 12.6), rel=1e-3)
    # The half-sine crosses the threshold asin(thr/A) L / pi after it starts.
    shift = [np.arcsin(THRESHOLD / PEAK) * slip / np.pi for slip in SLIPS]
    expected_slips = sorted(s - 2 * d for s, d in zip(SLIPS, shift, strict=True))
    np.testing.assert_allclose(sorted(metrics.regime_slip_durations_s), expected_slips, atol=2e-3)
    expected_sticks = [STICKS[k] + shift[k - 1] + shift[k] for k in range(3)]
    np.testing.assert_allclose(sorted(metrics.regime_stick_durations_s),
                               sorted(expected_sticks), atol=2e-3)
    assert metrics.period_s == pytest.approx(sum(STICKS + SLIPS) / 3, rel=1e-3)


def test_one_cycle_sine_without_stick():
    time = np.arange(0, 400, 0.02)
    speed = 10 + 4 * np.sin(2 * np.pi * time / 8.0)
    metrics = analyse(time, speed, omega=10.0)
    assert metrics.regime == 1
    assert metrics.stick_durations_s == []
    assert metrics.period_s == pytest.approx(8.0, rel=1e-4)
    assert metrics.gamma == pytest.approx(0.4, rel=1e-4)


def test_constant_speed_is_no_oscillation():
    time = np.arange(0, 100, 0.02)
    metrics = analyse(time, np.full(time.size, 12.0), omega=12.0)
    assert metrics.regime == 0 and metrics.gamma == 0.0 and metrics.period_s is None


def test_aperiodic_signal_has_no_regime():
    rng = np.random.default_rng(1)
    time = np.arange(0, 600, 0.02)
    periods = 6 + 3 * rng.random(200)
    phase = np.interp(time, np.concatenate([[0], np.cumsum(periods)]), np.arange(201))
    speed = 10 + 5 * np.sin(2 * np.pi * phase)
    assert analyse(time, speed, omega=10.0).regime is None


def test_bad_inputs():
    with pytest.raises(ConfigError, match="same length"):
        analyse(np.arange(5.0), np.arange(4.0), 1.0)
    with pytest.raises(ConfigError, match="outside the record"):
        analyse(np.arange(10.0), np.arange(10.0), 1.0, steady_from=20.0)
    with pytest.raises(ConfigError, match="omega must be positive"):
        severity(np.arange(3.0), 0.0)
