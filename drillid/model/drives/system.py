"""The string and its top drive as one linear system (the bit torque its only nonlinear input).

With a clamped top (the paper's case) the reduced model is the m modes of the string clamped
at the top, in the frame rotating at the set speed. With a drive the top moves: its angle
relative to the set angle, ``delta``, joins the coordinates. This is the Craig-Bampton
reduction with the top node as the boundary: the m clamped-top modes plus the rigid rotation of
the whole string with the top, so a stiff drive recovers the clamped model exactly and a free
one converges like any fixed-interface basis. With ``y = [q, delta]`` (unit modal masses):

    q''  - r delta''           + 2 zeta omega q' + omega^2 q = phi T + r Omega'
    -r^T q'' + J_top delta''                                 = T_motor + T - J_top Omega'

where ``r`` is the modal coupling of the rigid rotation (``ReducedModel.drive_coupling``),
``J_top`` the whole string's inertia plus the drive's (after inertia compensation), ``T`` the
torque the rock applies at the bit (minus the torque on bit) and ``T_motor`` the controller's
output, linear in ``delta``, ``delta'``, the string's torque at the top and the controller's
own states. The bit turns at ``Omega + delta' + phi . q'``.

The closed loop is checked at construction: a growing mode of the drive with the string (no
bit torque) is a controller tuning that cannot run, and the message names the drive's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drillid.errors import ConfigError
from drillid.model.drives.base import LinearController, StringProperties, TopDriveSpec
from drillid.model.string import ReducedModel, StringDescription

#: A mode grows when its real part exceeds this fraction of the fastest mode's frequency: below
#: it, numerical noise on the drive's double zero (a free top) or a growth slower than 1e-6 of
#: the fastest mode's rate.
GROWTH_TOLERANCE = 1e-7


def string_properties(string: StringDescription) -> StringProperties:
    """What a drive's defaults derive from: the top section's impedance, the first frequency."""
    top = string.sections[0]
    impedance = top.polar_moment_m4 * math.sqrt(top.shear_modulus_Pa * top.density_kg_m3)
    model = string.reduced
    return StringProperties(impedance_N_m_s_rad=impedance,
                            first_frequency_rad_s=float(model.omega_rad_s[0]),
                            string_inertia_kg_m2=model.string_inertia_kg_m2)


def driven_system(string: StringDescription) -> DrivenSystem | None:
    """The string with its top drive as one linear system; None for the clamped top."""
    if string.top_drive.clamped:
        return None
    return DrivenSystem.build(string.reduced, string.top_drive, string_properties(string))


@dataclass(frozen=True)
class DrivenSystem:
    """``x' = A x + B u`` for the string with its drive, ``u = [T, Omega']``.

    State ``x = [q (m), delta, q' (m), delta', xi (k)]``. Every output row gives a quantity as
    ``row_x @ x + row_u @ u``.

    Attributes
    ----------
    drive, values
        The drive's name and every parameter value (given or derived).
    controller
        Its state-space form.
    a_matrix, b_matrix
        ``A`` (n, n) and ``B`` (n, 2).
    bit_speed, bit_acceleration, top_speed, top_torque, motor_torque
        Output rows ``(row_x, row_u)``; the speeds are relative to the set speed and the
        accelerations to its rate (the frame rotates at Omega).
    modes
        Number of clamped-top modes m.
    """

    drive: str
    values: dict[str, float]
    controller: LinearController
    a_matrix: np.ndarray
    b_matrix: np.ndarray
    bit_speed: tuple[np.ndarray, np.ndarray]
    bit_acceleration: tuple[np.ndarray, np.ndarray]
    top_speed: tuple[np.ndarray, np.ndarray]
    top_torque: tuple[np.ndarray, np.ndarray]
    motor_torque: tuple[np.ndarray, np.ndarray]
    modes: int

    @property
    def n_state(self) -> int:
        return int(self.a_matrix.shape[0])

    @classmethod
    def build(cls, model: ReducedModel, spec: TopDriveSpec,
              string: StringProperties) -> DrivenSystem:
        """Assemble the closed loop of ``model`` with the drive ``spec``.

        Raises
        ------
        ConfigError
            For the clamped (``constant``) drive, which has no drive coordinates, and for a
            tuning whose closed loop with the string has a growing mode.
        """
        if spec.clamped:
            raise ConfigError("the constant drive clamps the top: it has no driven system")
        drive = spec.drive
        values = spec.values(string)
        controller = drive.controller(values)
        m, k = model.modes, controller.states
        dof = m + 1
        n = 2 * dof + k
        r, phi = model.drive_coupling, model.bit_shape
        top_inertia = model.string_inertia_kg_m2 + controller.inertia_kg_m2
        mass = np.eye(dof)
        mass[:m, m] = mass[m, :m] = -r
        mass[m, m] = top_inertia
        damping = np.zeros((dof, dof))
        damping[:m, :m] = np.diag(2 * model.damping * model.omega_rad_s)
        stiffness = np.zeros((dof, dof))
        stiffness[:m, :m] = np.diag(model.omega_rad_s**2)
        # The first element's torque, the one a controller can feed back without an algebraic
        # loop (the exact one below needs the top's acceleration, which the motor sets).
        torque_row = np.zeros(n)
        torque_row[:m] = -model.top_element_stiffness_N_m_rad * model.top_shape
        # Controller inputs sigma = [delta, delta', top torque] as rows over x.
        sigma = np.zeros((3, n))
        sigma[0, m] = 1.0
        sigma[1, dof + m] = 1.0
        sigma[2] = torque_row
        motor_x = controller.feedthrough @ sigma
        if k:
            motor_x[2 * dof:] += controller.output_matrix
        # Generalised forces: the motor acts on delta; T on q (phi) and delta (1).
        force_x = np.zeros((dof, n))
        force_x[:, :dof] = -stiffness
        force_x[:, dof:2 * dof] = -damping
        force_x[m] += motor_x
        force_u = np.zeros((dof, 2))
        force_u[:m, 0], force_u[m, 0] = phi, 1.0
        force_u[:m, 1], force_u[m, 1] = r, -top_inertia
        acceleration_x = np.linalg.solve(mass, force_x)
        acceleration_u = np.linalg.solve(mass, force_u)
        a_matrix = np.zeros((n, n))
        b_matrix = np.zeros((n, 2))
        a_matrix[:dof, dof:2 * dof] = np.eye(dof)
        a_matrix[dof:2 * dof] = acceleration_x
        b_matrix[dof:2 * dof] = acceleration_u
        if k:
            a_matrix[2 * dof:, 2 * dof:] = controller.state_matrix
            a_matrix[2 * dof:] += controller.input_matrix @ sigma
        bit_speed = np.zeros(n)
        bit_speed[dof:dof + m], bit_speed[dof + m] = phi, 1.0
        bit_acc_x = phi @ acceleration_x[:m] + acceleration_x[m]
        bit_acc_u = phi @ acceleration_u[:m] + acceleration_u[m]
        top_speed = np.zeros(n)
        top_speed[dof + m] = 1.0
        # The motor torque reported adds back the compensated inertia's share (its controller
        # feeds the top's absolute acceleration Omega' + delta'' forward).
        compensated = controller.compensated_inertia_kg_m2
        # The torque the drive gives the string, from the string's momentum balance
        # J_s (Omega' + delta'') - r . q'' = top torque + T: exact in steady rotation, where the
        # first element's twist, truncated to m modes, is 2 % low with 10 modes.
        inertia = model.string_inertia_kg_m2
        top_torque = (inertia * acceleration_x[m] - r @ acceleration_x[:m],
                      inertia * (acceleration_u[m] + np.array([0.0, 1.0])) - r @ acceleration_u[:m]
                      - np.array([1.0, 0.0]))
        motor_u = compensated * (acceleration_u[m] + np.array([0.0, 1.0]))
        system = cls(
            drive=spec.name, values=values, controller=controller, a_matrix=a_matrix,
            b_matrix=b_matrix, bit_speed=(bit_speed, np.zeros(2)),
            bit_acceleration=(bit_acc_x, bit_acc_u), top_speed=(top_speed, np.zeros(2)),
            top_torque=top_torque,
            motor_torque=(motor_x + compensated * acceleration_x[m], motor_u), modes=m,
        )
        system.check_stable(spec, string)
        return system

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.a_matrix)

    def check_stable(self, spec: TopDriveSpec, string: StringProperties) -> None:
        """Refuse a tuning whose closed loop with the string (no bit torque) has a growing mode."""
        eigenvalues = self.eigenvalues
        fastest = float(np.max(np.abs(eigenvalues)))
        growing = eigenvalues[eigenvalues.real > GROWTH_TOLERANCE * max(fastest, 1.0)]
        if growing.size:
            worst = growing[np.argmax(growing.real)]
            given = dict(spec.given)
            setting = ", ".join(f"{name} = {value:g}" for name, value in given.items())
            raise ConfigError(
                f"the {spec.name} top drive with {setting or 'its default values'} makes the "
                f"string unstable: the closed loop of drive and string has a growing mode "
                f"(growth rate {worst.real:.3g} 1/s at {abs(worst.imag) / (2 * math.pi):.3g} Hz) "
                f"even without the bit (all values: {spec.describe(string)}). Change "
                f"{', '.join(given) or 'the drive parameters'}; the defaults derived from the "
                "string are stable"
            )

    def initial_state(self, omega: float, model: ReducedModel) -> np.ndarray:
        """The string at rest while the top starts at the set speed (delta = delta' = 0, the
        controller's states zero: no motor torque at t = 0)."""
        x = np.zeros(self.n_state)
        dof = self.modes + 1
        x[dof:dof + self.modes] = omega * model.initial_velocity_per_omega
        return x
