"""Top-drive models against the wave equation: free ends, reflection at the top, bad input.

A uniform bar, free at the bit, driven at the top by a drive of impedance ``Z_d(s)``: a wave
arriving at the top is reflected with ``R(s) = (Z - Z_d) / (Z + Z_d)`` (``Z = J sqrt(G rho)``)
and at the free bit with +1, so the closed loop's eigenvalues are the roots of
``exp(2 s L / c) = R(s)``. The assembled system (string modes + drive + controller) must have
them; the drive's impedance is its documented closed form, written independently of its
state-space matrices.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from drillid.errors import ConfigError
from drillid.model.drives import TOP_DRIVES, TopDriveSpec, get_top_drive
from drillid.model.drives.system import driven_system, string_properties
from drillid.model.string import Section, StringDescription
from drillid.resources import FIELD_STRING, resource_path

PIPE = Section("pipe", 1000.0, 0.0595, 0.070, 220e9, 0.29, 7800.0)
WAVE_SPEED = PIPE.wave_speed_m_s
IMPEDANCE = PIPE.polar_moment_m4 * math.sqrt(PIPE.shear_modulus_Pa * PIPE.density_kg_m3)


def undamped_bar(elements: int = 400, modes: int = 40) -> StringDescription:
    return StringDescription(sections=(PIPE,), elements=elements, modes=modes,
                             damping_ratios=(), damping_ratio_rest=0.0)


def characteristic_root(start: complex, reflection, length: float) -> complex:
    """Newton on ``exp(2 s L / c) - R(s)`` from ``start``."""
    s = start
    for _ in range(60):
        value = cmath.exp(2 * s * length / WAVE_SPEED) - reflection(s)
        step = 1e-7 * abs(s)
        slope = (cmath.exp(2 * (s + step) * length / WAVE_SPEED) - reflection(s + step)
                 - value) / step
        s -= value / slope
    return s


def test_a_drive_without_gains_or_inertia_is_a_free_end():
    bar = undamped_bar().with_top_drive("pi", inertia_kg_m2=0.0, kp_N_m_s_rad=0.0,
                                        ki_N_m_rad=0.0)
    eigenvalues = driven_system(bar).eigenvalues
    # The free rigid rotation: a double eigenvalue at zero.
    assert np.sum(np.abs(eigenvalues) < 1e-6) == 2
    frequencies = np.sort(eigenvalues.imag[eigenvalues.imag > 1e-6])[:5] / (2 * math.pi)
    free_free = np.arange(1, 6) * WAVE_SPEED / (2 * PIPE.length_m)
    # Consistent-mass linear elements: above the exact value by about (k pi h / L)^2 / 24.
    np.testing.assert_allclose(frequencies, free_free, rtol=1.5e-4)
    assert np.all(frequencies >= free_free)
    assert np.max(np.abs(eigenvalues.real)) < 1e-9


CASES = [
    ("pi", dict(inertia_kg_m2=100.0, kp_N_m_s_rad=3 * IMPEDANCE, ki_N_m_rad=50 * IMPEDANCE),
     2e-4),
    ("pi", {}, 2e-4),
    ("ztorque", {}, 2e-3),
    ("ztorque", dict(inertia_compensation=0.5), 2e-4),
    # Its torque feedback reads the first element's torque, which lags the torque at the top
    # by half an element (h = 2.5 m): an error of order omega h / c, 1 % at 10 rad/s.
    ("softtorque", {}, 2e-2),
]


@pytest.mark.parametrize(("name", "values", "tolerance"), CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_the_closed_loop_has_the_modes_the_reflection_at_the_top_gives(name, values,
                                                                       tolerance):
    bar = undamped_bar().with_top_drive(name, **values)
    system = driven_system(bar)
    drive = get_top_drive(name)

    def reflection(s):
        z_drive = drive.impedance(s, system.values)
        return (IMPEDANCE - z_drive) / (IMPEDANCE + z_drive)

    oscillating = sorted((e for e in system.eigenvalues if e.imag > 1e-6), key=lambda e: e.imag)
    checked = 0
    for eigenvalue in oscillating[:5]:
        root = characteristic_root(eigenvalue, reflection, PIPE.length_m)
        assert abs(eigenvalue - root) <= tolerance * abs(root), (eigenvalue, root)
        checked += 1
    assert checked == 5
    # The drive absorbs: every mode decays (the bar itself has no damping).
    assert max(e.real for e in oscillating[:5]) < 0


def test_a_matched_drive_reflects_almost_nothing_and_a_stiff_one_almost_everything():
    properties = string_properties(undamped_bar())
    # From the first mode up; the matched drive's slow integral, ki = 0.1 omega_1 Z, reflects
    # |0.1 / (2 - 0.1 i)| = 5 % at the first mode and less above.
    for name, low, high in (("ztorque", 0.0, 0.051), ("pi", 0.97, 1.0)):
        drive = get_top_drive(name)
        values = drive.defaults(properties)
        for ratio in (1.0, 3.0, 10.0):
            frequency = ratio * properties.first_frequency_rad_s
            z_drive = drive.impedance(1j * frequency, values)
            magnitude = abs((IMPEDANCE - z_drive) / (IMPEDANCE + z_drive))
            assert low <= magnitude <= high, (name, frequency, magnitude)


@pytest.mark.parametrize("name", sorted(set(TOP_DRIVES) - {"constant"}))
def test_the_documented_impedance_is_the_one_of_the_controller(name):
    drive = get_top_drive(name)
    values = drive.defaults(string_properties(StringDescription.from_toml(
        resource_path(FIELD_STRING))))
    controller = drive.controller(values)
    for s in (0.1j, 0.83j, 3j, 0.2 + 1j):
        assert controller.impedance(s) == pytest.approx(drive.impedance(s, values), rel=1e-12)


def test_defaults_are_derived_from_the_string():
    field = StringDescription.from_toml(resource_path(FIELD_STRING))
    properties = string_properties(field)
    # The estimate for the paper's drill pipe: J sqrt(G rho) about 465 N m s/rad.
    assert properties.impedance_N_m_s_rad == pytest.approx(465, rel=0.01)
    assert properties.first_frequency_rad_s == pytest.approx(2 * math.pi * 0.1317, rel=1e-3)
    values = get_top_drive("ztorque").defaults(properties)
    assert values["impedance_N_m_s_rad"] == properties.impedance_N_m_s_rad
    stiffer = field.with_options(sections=tuple(
        Section(**{**s.__dict__, "outer_radius_m": s.outer_radius_m * 1.1})
        for s in field.sections))
    assert get_top_drive("ztorque").defaults(string_properties(stiffer))[
        "impedance_N_m_s_rad"] > 1.2 * values["impedance_N_m_s_rad"]


def test_a_top_drive_table_is_read_from_the_string_file(tmp_path):
    text = resource_path(FIELD_STRING).read_text()
    path = tmp_path / "driven.toml"
    path.write_text(text + '\n[top_drive]\nname = "pi"\nkp_N_m_s_rad = 465.0\n')
    string = StringDescription.from_toml(path)
    assert string.top_drive == TopDriveSpec("pi", (("kp_N_m_s_rad", 465.0),))
    assert string.structure_key() != StringDescription.from_toml(
        resource_path(FIELD_STRING)).structure_key()
    values = string.top_drive.values(string_properties(string))
    assert values["kp_N_m_s_rad"] == 465.0 and values["inertia_kg_m2"] == 1000.0


@pytest.mark.parametrize(("table", "message"), [
    ('name = "fast"', "unknown top drive 'fast'; choose one of constant, pi, softtorque, "
                      "ztorque"),
    ("kp_N_m_s_rad = 465.0", "[top_drive] needs name"),
    ('name = "pi"\nkp = 465.0', "has no parameter 'kp'"),
    ('name = "pi"\ninertia_kg_m2 = -5.0', "inertia_kg_m2 = -5 kg m^2 is not allowed"),
    ('name = "pi"\nki_N_m_rad = "high"', "ki_N_m_rad must be a number of N m/rad"),
    ('name = "ztorque"\ninertia_compensation = 1.5', "must be in [0, 1]"),
])
def test_a_bad_top_drive_table_names_the_parameter(tmp_path, table, message):
    path = tmp_path / "bad.toml"
    path.write_text(resource_path(FIELD_STRING).read_text() + f"\n[top_drive]\n{table}\n")
    with pytest.raises(ConfigError) as error:
        StringDescription.from_toml(path)
    assert message in str(error.value)
    assert "bad.toml" in str(error.value)


def test_an_unstable_tuning_is_refused_naming_its_values():
    field = StringDescription.from_toml(resource_path(FIELD_STRING))
    # Torque feedback through a pure integral speed loop: the loop overshoots and grows.
    unstable = field.with_top_drive("softtorque", kp_N_m_s_rad=0.0)
    with pytest.raises(ConfigError) as error:
        driven_system(unstable)
    text = str(error.value)
    assert "unstable" in text and "growing mode" in text and "kp_N_m_s_rad = 0" in text
    assert "Change kp_N_m_s_rad" in text


@pytest.mark.parametrize(("name", "values"), [
    ("pi", {}), ("softtorque", {}), ("ztorque", {}), ("ztorque", dict(inertia_compensation=0.3)),
])
def test_power_balance_holds_at_any_state(name, values):
    """d/dt (kinetic + strain energy) = motor power + bit power - modal damping, exactly.

    The energy is computed on the full finite-element mesh (its mass and stiffness matrices,
    absolute node speeds) plus the drive's own inertia, the rates from the assembled system's
    ``A x + B u``; the motor torque is the system's reported one. The identity holds for any
    state, so random states test every coupling term (the rigid rotation's modal coupling, the
    controller, the inertia compensation) at once.
    """
    field = StringDescription.from_toml(resource_path(FIELD_STRING))
    string = field.with_top_drive(name, **values)
    system = driven_system(string)
    model = string.reduced
    mass, stiffness = string.assemble()
    m, dof = model.modes, model.modes + 1
    drive_inertia = system.values["inertia_kg_m2"]
    omega = 12.6
    generator = np.random.default_rng(3)
    for _ in range(5):
        x = generator.normal(size=system.n_state) * np.r_[
            np.full(m, 1e-2), 0.1, np.full(m, 0.1), 0.5, np.full(system.n_state - 2 * dof, 1e2)]
        u = np.array([generator.normal() * 1e4, 0.0])  # applied bit torque; constant set speed
        rate = system.a_matrix @ x + system.b_matrix @ u
        q, speed_q, delta_dot = x[:m], x[dof:dof + m], x[dof + m]
        acceleration_q, delta_ddot = rate[dof:dof + m], rate[dof + m]
        nodes_speed = np.r_[0.0, model.shapes @ speed_q] + (omega + delta_dot)
        nodes_acceleration = np.r_[0.0, model.shapes @ acceleration_q] + delta_ddot
        twist = np.r_[0.0, model.shapes @ q]
        twist_rate = np.r_[0.0, model.shapes @ speed_q]
        energy_rate = (nodes_speed @ mass @ nodes_acceleration
                       + drive_inertia * (omega + delta_dot) * delta_ddot
                       + twist_rate @ stiffness @ twist)
        motor = system.motor_torque[0] @ x + system.motor_torque[1] @ u
        bit_speed = omega + delta_dot + model.bit_shape @ speed_q
        damping = np.sum(2 * model.damping * model.omega_rad_s * speed_q**2)
        power = motor * (omega + delta_dot) + u[0] * bit_speed - damping
        assert energy_rate == pytest.approx(power, rel=1e-9, abs=1e-6 * abs(motor * omega))


def test_docs_list_every_drive_parameter_with_its_unit_bounds_and_default_rule():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "top_drive.md").read_text()
    for name in sorted(TOP_DRIVES):
        for parameter in get_top_drive(name).parameters:
            upper = "inf" if parameter.upper == math.inf else f"{parameter.upper:g}"
            row = (f"| `{name}` | `{parameter.name}` | {parameter.unit} | "
                   f"[{parameter.lower:g}, {upper}] | {parameter.default_rule} |")
            assert row in text, row
