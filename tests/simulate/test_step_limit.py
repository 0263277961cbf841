"""The time step is refused beyond the scheme's limit on the string, and the limit means it.

The limits are derived again here from the analytic modes of a uniform bar, and their meaning
is checked on the step map the generated kernels actually compute: the exponential scheme
aliases the highest mode beyond its limit, the paper's scheme becomes unstable on it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.string import Section, StringDescription
from drillid.resources import FIELD_STRING, resource_path
from drillid.simulate.runner import Simulator
from drillid.simulate.schemes import get_scheme

# The field string's drill pipe alone, as a uniform fixed-free bar.
PIPE = dict(name="pipe", length_m=4733.6, inner_radius_m=0.0595, outer_radius_m=0.070,
            youngs_modulus_Pa=220e9, poisson_ratio=0.29, density_kg_m3=7800.0)
MODES = 5
DAMPING = 0.005  # every mode of the bar (damping_ratios = (), rest 0.005)


@pytest.fixture(scope="module")
def field() -> StringDescription:
    return StringDescription.from_toml(resource_path(FIELD_STRING))


@pytest.fixture(scope="module")
def bar() -> StringDescription:
    return StringDescription(sections=(Section(**PIPE),), elements=200, modes=MODES,
                             damping_ratios=(), damping_ratio_rest=DAMPING)


def highest_bar_frequency_hz() -> float:
    """f_k = (2k - 1) / (4 L) sqrt(G / rho) of a fixed-free bar, for k = MODES."""
    shear = PIPE["youngs_modulus_Pa"] / (2 * (1 + PIPE["poisson_ratio"]))
    wave_speed = math.sqrt(shear / PIPE["density_kg_m3"])
    return (2 * MODES - 1) / (4 * PIPE["length_m"]) * wave_speed


def test_exponential_limit_is_half_the_period_of_the_highest_mode(bar):
    period = 1.0 / highest_bar_frequency_hz()
    limit = get_scheme("exponential").step_limit(bar.reduced)
    # The FE mesh overestimates f_5 by about (k h)^2 / 24, 2e-4 here.
    assert limit.dt_s == pytest.approx(period / 2, rel=5e-4)
    assert limit.mode == MODES


def test_paper_limit_is_the_euler_cromer_stability_bound(bar):
    omega = 2 * math.pi * highest_bar_frequency_hz()
    bound = 2 * (math.sqrt(1 + DAMPING**2) - DAMPING) / omega
    limit = get_scheme("paper").step_limit(bar.reduced)
    assert limit.dt_s == pytest.approx(bound, rel=5e-4)
    assert get_scheme("paper-lagged").step_limit(bar.reduced).dt_s == limit.dt_s


def free_step_map(scheme_name: str, string: StringDescription, dt: float) -> np.ndarray:
    """The matrix of one step of the generated kernels with no bit torque and a steady drive."""
    scheme = get_scheme(scheme_name)
    kernels = scheme.kernels(BitRockLaw.named("paper"), string.modes)
    constants = scheme.constants(string.reduced, dt)
    z = np.array([0.0, 0.0, 10.0, 0.0])
    columns = []
    for unit in np.eye(kernels.n_state):
        xhat, _, _ = kernels.predict(unit, 0.0, z, z, constants)
        columns.append(np.asarray(kernels.update(xhat, 0.0, z, constants)).ravel())
    return np.column_stack(columns)


def test_exponential_step_map_aliases_the_highest_mode_beyond_the_limit(field):
    """The exact propagator's eigenvalues are exp((-zeta +/- i sqrt(1 - zeta^2)) omega dt):
    their angle over dt gives back every mode's frequency only while omega dt < pi."""
    model = field.reduced
    limit = get_scheme("exponential").step_limit(model).dt_s
    damped = model.omega_rad_s * np.sqrt(1 - model.damping**2)
    for factor, aliased in ((0.99, False), (1.01, True)):
        dt = factor * limit
        seen = np.sort(np.abs(np.angle(np.linalg.eigvals(free_step_map("exponential", field,
                                                                           dt)))))[1::2] / dt
        if aliased:
            # The highest mode now looks like one at 2 pi / dt - omega, below its true value.
            assert seen.max() < damped.max() * 0.99
            assert 2 * math.pi / dt - damped.max() == pytest.approx(
                np.sort(seen)[-1], rel=1e-6)
        else:
            np.testing.assert_allclose(seen, np.sort(damped), rtol=1e-9)


def test_paper_step_map_is_unstable_beyond_the_limit(field):
    limit = get_scheme("paper").step_limit(field.reduced).dt_s
    radius = {f: np.max(np.abs(np.linalg.eigvals(free_step_map("paper", field, f * limit))))
              for f in (0.99, 1.01)}
    assert radius[0.99] < 1.0
    assert radius[1.01] > 1.0 + 1e-3


def test_the_limit_on_the_field_string_is_set_by_its_tenth_mode(field):
    frequency = field.reduced.frequencies_hz[-1]
    # The tenth mode of the paper's string (its first five are checked in tests/model).
    assert frequency == pytest.approx(3.0905, abs=1e-3)
    exponential = get_scheme("exponential").step_limit(field.reduced)
    assert exponential.dt_s == pytest.approx(1 / (2 * frequency), rel=1e-12)
    assert exponential.dt_s == pytest.approx(0.1618, abs=1e-4)
    assert get_scheme("paper").step_limit(field.reduced).dt_s == pytest.approx(0.1025, abs=1e-4)


@pytest.mark.parametrize(("scheme", "dt", "output_dt"),
                         [("exponential", 5.0, 0.02), ("exponential", 0.17, 1.0),
                          ("paper", 0.11, 1.0), ("paper", 0.2, 0.02)])
def test_a_step_beyond_the_limit_is_refused_naming_it_and_the_option(field, scheme, dt,
                                                                      output_dt):
    limit = get_scheme(scheme).step_limit(field.reduced).dt_s
    with pytest.raises(ConfigError, match="accuracy limit") as caught:
        Simulator(field, scheme=scheme, dt=dt, output_dt=output_dt)
    message = str(caught.value)
    assert f"dt <= {limit:.4g} s" in message
    assert "--dt" in message and "mode 10" in message


def test_a_step_above_the_output_interval_is_refused(field):
    with pytest.raises(ConfigError, match=r"above the output interval 0\.02 s") as caught:
        Simulator(field, dt=0.05)
    assert "--dt <= 0.02" in str(caught.value)


@pytest.mark.parametrize(("scheme", "dt", "modes"),
                         [("exponential", None, 10), ("exponential", 0.02, 10),
                          ("paper", None, 10), ("exponential", None, 40),
                          ("exponential", 0.16, 10)])
def test_default_and_converged_steps_are_accepted(field, scheme, dt, modes):
    """The defaults, the largest step of the validation's convergence table (20 ms, error
    below 0.01 %), 40 modes at the default, and a step just inside the limit."""
    string = field.with_options(modes=modes)
    simulator = Simulator(string, scheme=scheme, dt=dt, output_dt=0.2 if dt == 0.16 else 0.02)
    assert simulator.dt == (dt or get_scheme(scheme).default_dt)
    assert simulator.dt <= simulator.step_limit.dt_s


def test_the_default_step_follows_a_finer_output_grid(field):
    assert Simulator(field, output_dt=0.001).dt == 0.001
    assert Simulator(field, scheme="paper", output_dt=0.001).dt == 0.512e-3


def test_a_step_just_inside_the_limit_runs(field):
    """0.99 of the limit: accepted and the run completes (the paper's scheme stays stable)."""
    limit = get_scheme("paper").step_limit(field.reduced).dt_s
    result = Simulator(field, scheme="paper", dt=0.99 * limit, output_dt=1.0).run(12.6, 50.0)
    assert np.all(np.isfinite(result.bit_speed))
