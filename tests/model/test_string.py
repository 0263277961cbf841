"""String model: FE assembly and modes against analytic solutions; bad descriptions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize

from drillid.errors import ConfigError
from drillid.model.string import Section, StringDescription

ROOT = Path(__file__).resolve().parents[2]
FIELD = ROOT / "calibration" / "field_string.toml"

PIPE = dict(name="pipe", length_m=1000.0, inner_radius_m=0.05, outer_radius_m=0.07,
            youngs_modulus_Pa=210e9, poisson_ratio=0.3, density_kg_m3=7850.0)


def uniform_bar(elements: int = 200, modes: int = 5, **extra) -> StringDescription:
    return StringDescription(sections=(Section(**PIPE),), elements=elements, modes=modes, **extra)


def test_uniform_bar_frequencies_match_the_wave_equation():
    bar = uniform_bar()
    wave_speed = math.sqrt(PIPE["youngs_modulus_Pa"] / (2 * 1.3) / PIPE["density_kg_m3"])
    analytic = [(2 * k - 1) / (4 * PIPE["length_m"]) * wave_speed for k in range(1, 6)]
    numeric = bar.reduced.all_frequencies_hz[:5]
    # Consistent-mass linear elements overestimate by about (k h)^2 / 24: 1e-4 here.
    np.testing.assert_allclose(numeric, analytic, rtol=3e-4)
    assert np.all(numeric >= np.array(analytic))  # consistent mass: upper bounds


def test_lumped_bit_inertia_matches_the_transcendental_equation():
    # Tip inertia equal to the bar's own inertia: x tan x = rho J L / J_bit = 1.
    section = Section(**PIPE)
    bar_inertia = section.density_kg_m3 * section.polar_moment_m4 * section.length_m
    bar = uniform_bar(elements=400, bit_inertia_kg_m2=bar_inertia)
    root = scipy.optimize.brentq(lambda x: x * math.tan(x) - 1.0, 0.1, 1.5)
    analytic = root * section.wave_speed_m_s / (2 * math.pi * section.length_m)
    assert bar.reduced.all_frequencies_hz[0] == pytest.approx(analytic, rel=1e-4)


def test_paper_string_first_five_frequencies_within_one_percent():
    string = StringDescription.from_toml(FIELD)
    ours = string.reduced.all_frequencies_hz[:5]
    np.testing.assert_allclose(ours, [0.13, 0.42, 0.74, 1.07, 1.41], rtol=0.013)
    # The paper rounds to two decimals; the independent implementation of the design notes
    # gives 0.1317, 0.4199, 0.7386, 1.0709, 1.4088 Hz.
    np.testing.assert_allclose(ours, [0.1317, 0.4199, 0.7386, 1.0709, 1.4088], atol=1e-4)


def test_modes_are_mass_normalised_and_initial_condition_projects_rest():
    string = uniform_bar(elements=50, modes=50)
    model = string.reduced
    mass, _ = string.assemble()
    shapes = model.shapes
    np.testing.assert_allclose(shapes.T @ mass[1:, 1:] @ shapes, np.eye(50), atol=1e-10)
    # With every mode kept, Eq. (10) reproduces u'(0) = -Omega at every free node.
    np.testing.assert_allclose(shapes @ model.initial_velocity_per_omega, -1.0, atol=1e-9)


def test_several_sections_and_explicit_element_counts():
    bha = dict(PIPE, name="bha", length_m=100.0, inner_radius_m=0.03, outer_radius_m=0.08)
    string = StringDescription(sections=(Section(**PIPE), Section(**bha)), elements=110)
    assert string.element_counts() == [100, 10]
    assert string.node_positions_m()[-1] == pytest.approx(1100.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"length_m": -5.0}, "length_m must be a positive number"),
        ({"inner_radius_m": 0.08}, "inner radius .* must be smaller than the outer radius"),
        ({"poisson_ratio": 0.7}, "poisson_ratio"),
    ],
)
def test_bad_sections_are_rejected(change, message):
    with pytest.raises(ConfigError, match=message):
        Section(**{**PIPE, **change})


def test_more_modes_than_degrees_of_freedom():
    with pytest.raises(ConfigError, match="exceeds the 20 degrees of freedom"):
        uniform_bar(elements=20, modes=25)


def test_malformed_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[[sections]\nlength_m = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        StringDescription.from_toml(path)


def test_unknown_and_missing_keys(tmp_path):
    text = FIELD.read_text()
    path = tmp_path / "typo.toml"
    path.write_text(text.replace("outer_radius_m = 0.070", "outer_radius = 0.070"))
    with pytest.raises(ConfigError, match="unknown key"):
        StringDescription.from_toml(path)
    with pytest.raises(ConfigError, match="not found"):
        StringDescription.from_toml(tmp_path / "absent.toml")


def test_element_counts_must_agree(tmp_path):
    path = tmp_path / "count.toml"
    path.write_text(FIELD.read_text().replace("elements = 100", "elements = 120"))
    with pytest.raises(ConfigError, match="add up to 100"):
        StringDescription.from_toml(path)
