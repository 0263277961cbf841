"""Simulations with a top drive: the stiff limit, what the top reports, impedance matching."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.errors import ConfigError
from drillid.model.drives.system import string_properties
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, resource_path
from drillid.simulate.runner import Simulator
from tests.simulate import reference_loop
from tests.simulate.test_driver import both


@pytest.fixture(scope="module")
def field() -> StringDescription:
    return StringDescription.from_toml(resource_path(FIELD_STRING))


@pytest.fixture(scope="module")
def clamped_run(field):
    return Simulator(field).run(12.6, 2000.0)


def stiff_pi(field: StringDescription, gain_per_impedance: float) -> StringDescription:
    properties = string_properties(field)
    kp = gain_per_impedance * properties.impedance_N_m_s_rad
    return field.with_top_drive("pi", kp_N_m_s_rad=kp,
                                ki_N_m_rad=0.2 * properties.first_frequency_rad_s * kp)


def test_a_stiff_pi_drive_reproduces_the_constant_speed_response(field, clamped_run):
    clamped = clamped_run.metrics()
    errors = []
    for gain in (300.0, 1000.0):
        driven = Simulator(stiff_pi(field, gain)).run(12.6, 2000.0).metrics()
        assert driven.gamma == pytest.approx(clamped.gamma, rel=0.01)
        assert driven.period_s == pytest.approx(clamped.period_s, rel=0.01)
        errors.append(abs(driven.gamma / clamped.gamma - 1))
    # The clamped top is the limit: the gap closes like 1 / kp (reflection -1 + 2 Z / kp).
    assert errors[1] < errors[0] / 2.5
    assert clamped.gamma == pytest.approx(1.007, abs=0.002)  # the paper's case sticks and slips


def test_the_top_reports_its_speed_and_the_torques_that_balance_the_bit(field, clamped_run):
    # Clamped: the top turns at Omega; over the steady state the torque it gives the string
    # balances the torque on bit (the string's angular momentum is periodic).
    frame = clamped_run.frame()
    steady = frame[frame["time_s"] >= 1000.0]
    assert np.all(steady["top_speed_rad_s"] == 12.6)
    assert steady["top_torque_Nm"].mean() == pytest.approx(steady["torque_on_bit_Nm"].mean(),
                                                           rel=2e-3)
    # A matched drive in steady rotation: every torque equals the law's at the set speed.
    matched = field.with_top_drive("pi", kp_N_m_s_rad=465.0, ki_N_m_rad=10.0)
    last = Simulator(matched).run(12.6, 2000.0).frame().iloc[-1]
    expected = float(BitRockLaw.named("paper").evaluate([12.6])[0])  # 12 440 N m
    assert last["top_speed_rad_s"] == pytest.approx(12.6, abs=1e-6)
    for column in ("top_torque_Nm", "motor_torque_Nm"):
        assert last[column] == pytest.approx(last["torque_on_bit_Nm"], rel=1e-6)
    assert last["torque_on_bit_Nm"] == pytest.approx(expected, rel=1e-6)


def test_impedance_matching_removes_the_stick_slip_of_the_printed_law(field, clamped_run):
    """The issue's independent check (free top, 1000 kg m^2, c (Omega - w_top) plus a slow
    integral, printed law, 12.6 rad/s): c = 465 N m s/rad leaves no oscillation, against
    gamma 1.007 with the clamped top."""
    assert clamped_run.metrics().gamma > 1.0
    for drive in (field.with_top_drive("pi", kp_N_m_s_rad=465.0, ki_N_m_rad=10.0),
                  field.with_top_drive("ztorque"), field.with_top_drive("softtorque")):
        metrics = Simulator(drive).run(12.6, 2000.0).metrics()
        assert metrics.gamma < 0.01, drive.top_drive


def test_a_driven_run_agrees_step_for_step_with_the_transcription(field, monkeypatch):
    simulator = Simulator(field.with_top_drive("softtorque", kp_N_m_s_rad=2000.0))
    compiled, transcribed = both(simulator, lambda s: s.run(12.6, 20.0), monkeypatch)
    assert np.ptp(compiled.frame()["top_speed_rad_s"]) > 0.1  # the top moves
    np.testing.assert_allclose(compiled.data, transcribed.data, rtol=1e-9, atol=1e-8)
    for key in ("residual_evaluations", "max_evaluations_in_step", "failed_steps", "steps"):
        assert compiled.stats[key] == transcribed.stats[key], key


def test_only_the_exponential_scheme_takes_a_drive(field):
    with pytest.raises(ConfigError, match="needs the exponential scheme"):
        Simulator(field.with_top_drive("pi"), scheme="paper")


def test_simulate_takes_a_top_drive_and_reports_it(tmp_path):
    summary_path = tmp_path / "run.json"
    result = CliRunner().invoke(cli, ["simulate", "--omega", "12.6", "--duration", "300",
                                      "--top-drive", "pi:kp_N_m_s_rad=465,ki_N_m_rad=10",
                                      "--json", str(summary_path)])
    assert result.exit_code == 0, result.output
    assert "top drive pi: inertia_kg_m2 = 1000 (default), kp_N_m_s_rad = 465," in result.output
    drive = json.loads(summary_path.read_text())["top_drive"]
    assert drive["name"] == "pi" and drive["given"] == ["ki_N_m_rad", "kp_N_m_s_rad"]
    assert drive["values"]["inertia_kg_m2"] == 1000.0


@pytest.mark.parametrize(("option", "message"), [
    ("fast", "unknown top drive 'fast'"),
    ("pi:kp=3", "has no parameter 'kp'"),
    ("pi:kp_N_m_s_rad", "--top-drive"),
    ("softtorque:kp_N_m_s_rad=0", "makes the string unstable"),
])
def test_a_bad_top_drive_option_is_refused_with_its_reason(option, message):
    result = CliRunner().invoke(cli, ["simulate", "--omega", "12.6", "--duration", "10",
                                      "--top-drive", option])
    assert result.exit_code != 0
    assert message in result.output


def test_the_clamped_string_driven_by_the_driven_top_speed_reproduces_the_bit(field):
    """Two models of one string: the closed loop with a PI drive, and the paper's clamped
    string whose top follows that run's top speed (as a measured top speed drives it). Below
    the top they are the same string, so the bit must turn the same way; what separates them
    is the 50-Hz sampling of the top speed and its derivative (np.gradient)."""
    driven = field.with_top_drive("pi", inertia_kg_m2=1500.0, kp_N_m_s_rad=20000.0,
                                  ki_N_m_rad=3000.0)
    closed_loop = Simulator(driven).run(12.6, 300.0).frame()
    assert np.ptp(closed_loop["top_speed_rad_s"][5000:]) > 0.5  # the top moves
    prescribed = Simulator(field).run(
        12.6, 300.0, top_speed=closed_loop["top_speed_rad_s"].to_numpy()).frame()
    difference = prescribed["bit_speed_rad_s"] - closed_loop["bit_speed_rad_s"]
    assert np.sqrt(np.mean(difference**2)) < 0.05  # 0.2 % of the 26-rad/s swing
    assert np.max(np.abs(difference)) < 0.25


class RecordingKernels:
    """The kernels of a simulator, recording the state and applied torque of every step (the
    transcription observes each new state once)."""

    def __init__(self, kernels):
        self.kernels = kernels
        self.states: list[np.ndarray] = []
        self.torques: list[float] = []

    def __getattr__(self, name):
        return getattr(self.kernels, name)

    def observe(self, x, torque, z, c):
        self.states.append(np.asarray(x, dtype=float).ravel().copy())
        self.torques.append(float(torque))
        return self.kernels.observe(x, torque, z, c)


def test_energy_over_a_stick_slip_cycle_balances(field, monkeypatch):
    """Motor work + bit work - modal damping = change of the stored energy, over a stick-slip
    cycle of the stepped simulation (the compiled kernels through the transcription, which
    exposes every step's state). The energy is the full mesh's (its mass and stiffness
    matrices, absolute node speeds) plus the drive inertia's; the powers are integrated by the
    trapezoid rule over the 10-ms steps."""
    string = field.with_top_drive("pi")
    simulator = Simulator(string, dt=0.01)
    recording = RecordingKernels(simulator.kernels)
    monkeypatch.setattr(simulator, "_integrate",
                        lambda plan: reference_loop.integrate(recording, plan))
    result = simulator.run(12.6, 20.0)
    assert result.metrics(steady_from=0.0).speed_min < 1.0  # it sticks: a stick-slip cycle
    system, model = simulator.driven, string.reduced
    mass, stiffness = string.assemble()
    m, dof = model.modes, model.modes + 1
    drive_inertia = system.values["inertia_kg_m2"]
    states, torques = np.array(recording.states), np.array(recording.torques)
    q, speed_q, delta_dot = states[:, :m], states[:, dof:dof + m], states[:, dof + m]
    nodes_speed = np.hstack([np.zeros((len(states), 1)), speed_q @ model.shapes.T]) \
        + (12.6 + delta_dot)[:, None]
    twist = np.hstack([np.zeros((len(states), 1)), q @ model.shapes.T])
    energy = (0.5 * np.einsum("ni,ij,nj->n", nodes_speed, mass, nodes_speed)
              + 0.5 * drive_inertia * (12.6 + delta_dot) ** 2
              + 0.5 * np.einsum("ni,ij,nj->n", twist, stiffness, twist))
    motor = states @ system.motor_torque[0] + torques * system.motor_torque[1][0]
    bit_speed = 12.6 + delta_dot + speed_q @ model.bit_shape
    damping = np.sum(2 * model.damping * model.omega_rad_s * speed_q**2, axis=1)
    power = motor * (12.6 + delta_dot) + torques * bit_speed - damping
    # One cycle (9 s) from 10 s on, past the start-up.
    first, last = 1000, 1900
    work = np.trapezoid(power[first:last + 1], dx=0.01)
    gross = np.trapezoid(np.abs(motor * (12.6 + delta_dot))[first:last + 1], dx=0.01)
    # Measured: the two sides agree to 0.1 J of 1.35 MJ of motor work; the modal damping
    # alone dissipates 3.9 kJ over the cycle, so leaving any term out fails by far.
    assert energy[last] - energy[first] == pytest.approx(work, abs=1e-5 * gross)
    assert np.trapezoid(damping[first:last + 1], dx=0.01) > 100 * 1e-5 * gross
