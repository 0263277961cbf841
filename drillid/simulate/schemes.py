"""Fixed-step schemes for the reduced model, written as symbolic CasADi kernels.

Every scheme advances the modal state ``x = [q, q']`` (plus scheme-specific extras) from
``t_n`` to ``t_{n+1}`` with the bit torque **implicit** at ``t_{n+1}``. Because the hysteresis
term makes the torque depend on the bit acceleration, which depends on the torque, each scheme is
arranged so that, at ``t_{n+1}``,

    bit speed        w = w* + c_w T
    bit acceleration a = a* + c_a T

are affine in the unknown applied torque T, with ``w*``, ``a*`` known from the previous state and
``c_w``, ``c_a`` constants of the scheme. The torque then solves the scalar equation

    R(T) = T + tob(w* + c_w T, a* + c_a T, t, channels) (1 + eta) = 0,

whose left side is monotone increasing in T (``tob`` rises with speed through the Coulomb term
and with acceleration through the hysteresis term), so the root is unique. The integrator solves
it to tolerance at every step with a safeguarded Newton iteration (see ``driver.c``).

A scheme provides five CasADi functions, all taking the constants vector ``c`` as an input so
that one compiled library serves every string, damping and time step with the same structure:

``start(x, z, c) -> (w*, a*)``
    the instantaneous problem at a given state (initial condition), ``c_w = 0`` and
    ``c_a = c[C_A0]``.
``predict(x, T_prev, z_prev, z_next, c) -> (xhat, w*, a*)``
``residual(T, w*, a*, z, p, c) -> (R, dR/dT, w, a, tob, d2R/dT2, d3R/dT3, reach)``
``update(xhat, T, z_next, c) -> x_next``
``observe(x, T, z, c) -> [top speed, top torque, motor torque]``
    what a top-drive recorder measures at a state: the top's speed, the torque the top gives
    the string (from the string's momentum balance, see :meth:`Scheme.observer`) and the torque
    the motor applies; with the clamped top the speed is Omega and the motor's torque the one
    that holds the top at it.

``z = [t, eta, omega, omega_dot, channels...]`` are the inputs at one instant.

Every scheme also states the largest time step it allows on a model (:meth:`Scheme.step_limit`),
derived from the retained modes: a fixed step cannot follow a mode it samples less than twice
per period (the sampling theorem), and an explicit modal update must stay stable on the fastest
mode. The simulator refuses a larger step.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.linalg

from drillid.errors import ConfigError
from drillid.model.law import BitRockLaw
from drillid.model.string import ReducedModel

#: Positions in the input vector z.
Z_TIME, Z_ETA, Z_OMEGA, Z_OMEGA_DOT = 0, 1, 2, 3
BASE_INPUTS = ("time_s", "eta", "top_speed_rad_s", "top_acceleration_rad_s2")


@dataclass(frozen=True)
class StepLimit:
    """The largest time step a scheme allows on a model, and the mode and rule that set it.

    Attributes
    ----------
    dt_s
        The limit [s]: steps above it are refused.
    mode
        The mode that sets it (1 = the fundamental).
    frequency_hz
        That mode's natural frequency [Hz].
    rule
        The rule in words, for messages.
    """

    dt_s: float
    mode: int
    frequency_hz: float
    rule: str


@dataclass(frozen=True)
class Kernels:
    """The symbolic functions of one scheme for one model structure."""

    start: ca.Function
    predict: ca.Function
    residual: ca.Function
    update: ca.Function
    observe: ca.Function
    n_state: int
    n_inputs: int
    n_constants: int

    def functions(self) -> list[ca.Function]:
        return [self.start, self.predict, self.residual, self.update, self.observe]


class Scheme:
    """Base class: a named fixed-step scheme.

    Subclasses define :meth:`layout` (how many constants), :meth:`constants` (their values for a
    model and step) and :meth:`predictor` (the symbolic predictor and update).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    default_dt: ClassVar[float] = 0.0
    #: Whether ``dt = "auto"`` measures this scheme's step (drillid.simulate.convergence);
    #: False where the step is part of the scheme's definition.
    step_by_accuracy: ClassVar[bool] = True

    # Constants common to every scheme, at the start of c: c_w, c_a, c_a0 (instantaneous),
    # then omega (m), zeta (m), phi (m), r (m), and for the observations the string's inertia.
    C_W, C_A, C_A0 = 0, 1, 2
    COMMON = 3

    def n_state(self, modes: int) -> int:
        return 2 * modes

    def n_model_constants(self, modes: int) -> int:
        return 4 * modes + 1

    def n_constants(self, modes: int) -> int:
        return self.COMMON + self.n_model_constants(modes) + self.n_scheme_constants(modes)

    def n_scheme_constants(self, modes: int) -> int:
        return 0

    def modal_block(self, c: ca.SX, modes: int) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        base = self.COMMON
        omega = c[base : base + modes]
        zeta = c[base + modes : base + 2 * modes]
        phi = c[base + 2 * modes : base + 3 * modes]
        r = c[base + 3 * modes : base + 4 * modes]
        return omega, zeta, phi, r

    def string_inertia(self, c: ca.SX, modes: int) -> ca.SX:
        return c[self.COMMON + 4 * modes]

    def scheme_constants(self, c: ca.SX, modes: int) -> ca.SX:
        start = self.COMMON + self.n_model_constants(modes)
        return c[start : start + self.n_scheme_constants(modes)]

    # ------------------------------------------------------------------ numeric constants
    def constants(self, model: ReducedModel, dt: float) -> np.ndarray:
        """The constants vector ``c`` for ``model`` and step ``dt``."""
        self.check_dt(dt)
        extra, c_w, c_a = self.numeric(model, dt)
        phi = model.bit_shape
        return np.concatenate(
            [
                [c_w, c_a, float(phi @ phi)],
                model.omega_rad_s,
                model.damping,
                phi,
                model.drive_coupling,
                [model.string_inertia_kg_m2],
                extra,
            ]
        )

    def numeric(self, model: ReducedModel, dt: float) -> tuple[np.ndarray, float, float]:
        raise NotImplementedError

    def check_dt(self, dt: float) -> None:
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"time step dt must be a positive number of seconds, got {dt!r}")

    def step_limit(self, model: ReducedModel) -> StepLimit:
        """The largest step on ``model``: the highest retained mode sampled twice per period.

        The bit torque couples every retained mode to the bit speed, and a fixed step sees the
        motion only at the step times. By the sampling theorem a mode of angular frequency
        ``omega`` is followed only while ``omega dt < pi`` (``dt < T / 2``, T its period);
        beyond that the fastest mode's exchange with the bit aliases to a lower frequency, and
        refining no longer converges smoothly. The natural (undamped) frequency is used: the
        damped one is lower by a factor ``sqrt(1 - zeta^2)``, a few parts in 1e5 here.
        Schemes with a stricter bound (an explicit update's stability) override this.
        """
        index = int(np.argmax(model.omega_rad_s))
        omega = float(model.omega_rad_s[index])
        return StepLimit(
            dt_s=math.pi / omega, mode=index + 1, frequency_hz=omega / (2 * math.pi),
            rule="a fixed step must sample every retained mode at least twice per period "
                 "(dt <= T / 2 of the highest mode)",
        )

    # ------------------------------------------------------------------ symbolic
    def predictor(
        self, x: ca.SX, t_prev: ca.SX, z_prev: ca.SX, z_next: ca.SX, c: ca.SX, modes: int
    ) -> tuple[ca.SX, ca.SX, ca.SX]:
        raise NotImplementedError

    def updater(self, xhat: ca.SX, torque: ca.SX, z_next: ca.SX, c: ca.SX, modes: int) -> ca.SX:
        raise NotImplementedError

    def acceleration_star(self, q, p, z, c, modes):
        """Bit acceleration at a state with zero bit torque: Omega' + phi . q''(T = 0)."""
        omega, zeta, phi, r = self.modal_block(c, modes)
        modal = -(omega**2) * q - 2 * zeta * omega * p + r * z[Z_OMEGA_DOT]
        return z[Z_OMEGA_DOT] + ca.dot(phi, modal)

    def start_outputs(self, x: ca.SX, z: ca.SX, c: ca.SX, modes: int) -> tuple[ca.SX, ca.SX]:
        """(w*, a*) of the instantaneous problem at state ``x`` (``c_w = 0``, ``c_a = c_a0``)."""
        q, qdot = x[:modes], x[modes : 2 * modes]
        _, _, phi, _ = self.modal_block(c, modes)
        return z[Z_OMEGA] + ca.dot(phi, qdot), self.acceleration_star(q, qdot, z, c, modes)

    def observer(self, x: ca.SX, torque: ca.SX, z: ca.SX, c: ca.SX, modes: int) -> ca.SX:
        """[top speed, top torque, motor torque] at state ``x`` with applied bit torque T.

        The clamped top turns at Omega. The torque it gives the string is the string's
        momentum balance, ``J_s Omega' - r . q'' - T`` (``J_s`` the whole string's inertia;
        the rigid rotation's equation of :mod:`drillid.model.drives.system` with the top held):
        exact in steady rotation, where the first element's twist, truncated to m modes, is
        2 % low with 10 modes. With no drive inertia the motor's torque is the same.
        """
        omega, zeta, phi, r = self.modal_block(c, modes)
        q, p = x[:modes], x[modes : 2 * modes]
        modal_acc = (-(omega**2) * q - 2 * zeta * omega * p + phi * torque
                     + r * z[Z_OMEGA_DOT])
        top_torque = (self.string_inertia(c, modes) * z[Z_OMEGA_DOT] - ca.dot(r, modal_acc)
                      - torque)
        return ca.vertcat(z[Z_OMEGA], top_torque, top_torque)

    def kernels(self, law: BitRockLaw, modes: int) -> Kernels:
        """Build the four CasADi functions for ``law`` and ``modes`` elastic modes."""
        nx = self.n_state(modes)
        nz = len(BASE_INPUTS) + len(law.channels)
        nc = self.n_constants(modes)
        n_params = len(law.parameters)
        x = ca.SX.sym("x", nx)
        t_prev = ca.SX.sym("T_prev")
        z_prev = ca.SX.sym("z_prev", nz)
        z_next = ca.SX.sym("z_next", nz)
        c = ca.SX.sym("c", nc)
        p = ca.SX.sym("p", n_params)

        w0, a0 = self.start_outputs(x, z_next, c, modes)
        start = ca.Function("drillid_start", [x, z_next, c], [w0, a0],
                            ["x", "z", "c"], ["w_star", "a_star"])

        xhat, w_star, a_star = self.predictor(x, t_prev, z_prev, z_next, c, modes)
        predict = ca.Function(
            "drillid_predict", [x, t_prev, z_prev, z_next, c], [xhat, w_star, a_star],
            ["x", "T_prev", "z_prev", "z_next", "c"], ["xhat", "w_star", "a_star"],
        )

        torque = ca.SX.sym("T")
        ws, as_ = ca.SX.sym("w_star"), ca.SX.sym("a_star")
        w = ws + c[self.C_W] * torque
        a = as_ + c[self.C_A] * torque
        channels = z_next[len(BASE_INPUTS) :]
        tob = law.expression(w, a, z_next[Z_TIME], channels, p)
        residual_value = torque + tob * (1.0 + z_next[Z_ETA])
        # The second and third derivatives let the driver take the root of R's quadratic
        # Taylor model and accept it when the cubic term is far below the tolerance, without
        # another evaluation; they cost multiplications only (the transcendental functions are
        # shared with R).
        slope = ca.jacobian(residual_value, torque)
        curvature = ca.jacobian(slope, torque)
        third = ca.jacobian(curvature, torque)
        # How far in T that model may be trusted: half the distance to zero speed (the law's
        # kink) and half of every switch's width, in speed and in acceleration, through the
        # kinematics' sensitivities c_w, c_a.
        speed_width, acceleration_width = law.switch_widths(w, a, z_next[Z_TIME], channels, p)
        reach = ca.fmin(
            0.5 * ca.fmin(ca.fabs(w), speed_width) / ca.fabs(c[self.C_W]),
            0.5 * acceleration_width / ca.fabs(c[self.C_A]),
        )
        # Common subexpression elimination: the derivatives repeat R's subexpressions (a third
        # of the residual's instructions on the paper's law).
        residual = ca.Function(
            "drillid_residual",
            [torque, ws, as_, z_next, p, c],
            [residual_value, slope, w, a, tob * (1 + z_next[Z_ETA]), curvature, third, reach],
            ["T", "w_star", "a_star", "z", "p", "c"],
            ["R", "dR", "w", "a", "tob", "d2R", "d3R", "reach"],
            {"cse": True},
        )

        xnext = self.updater(x, torque, z_next, c, modes)
        update = ca.Function("drillid_update", [x, torque, z_next, c], [xnext],
                             ["xhat", "T", "z_next", "c"], ["x_next"])
        observe = ca.Function("drillid_observe", [x, torque, z_next, c],
                              [self.observer(x, torque, z_next, c, modes)],
                              ["x", "T", "z", "c"], ["observed"])
        return Kernels(start, predict, residual, update, observe, nx, nz, nc)


@functools.lru_cache(maxsize=4096)
def _mode_matrices(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, ...]:
    """:meth:`ExponentialScheme.mode_matrices`, computed once per (omega, zeta, dt).

    Every simulator computes its constants, and a cycle fit builds one per simulation on the
    same string (hundreds per fit): each mode's 4x4 matrix exponential was recomputed with
    the same inputs every time (measured: 50 s of expm in tests/identify/test_cyclefit.py on a
    loaded 2-core machine). A pure function of its three numbers, so the cache changes no
    value.
    """
    a_matrix = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])
    augmented = np.zeros((4, 4))
    augmented[:2, :2] = a_matrix * dt
    augmented[:2, 2] = np.array([0.0, 1.0]) * dt
    augmented[2, 3] = 1.0
    exponential = scipy.linalg.expm(augmented)
    propagator = exponential[:2, :2]
    gamma_0 = exponential[:2, 2]  # integral of e^{A(h-s)} B ds
    gamma_1 = exponential[:2, 3]  # integral of e^{A(h-s)} B s/h ds
    return propagator, gamma_0 - gamma_1, gamma_1


class ExponentialScheme(Scheme):
    """Exact propagation of every modal oscillator over the step, bit torque implicit.

    Each mode ``q'' + 2 zeta omega q' + omega^2 q = F(t)`` is advanced exactly (matrix
    exponential) for a forcing ``F`` that varies linearly over the step between its values at
    ``t_n`` and ``t_{n+1}`` (first-order hold), ``F = phi T + r Omega'``. The torque at
    ``t_{n+1}`` is the unknown of the implicit equation. The linear part carries no
    discretisation error at all, so the step is limited only by how fast the bit torque changes,
    which allows steps some ten times larger than the explicit schemes at equal accuracy.

    Step limit: the propagation is stable for any step, so the limit is the sampling one of
    :meth:`Scheme.step_limit`, ``dt <= pi / omega_max``: the first-order hold of the bit torque
    must see the highest retained mode at least twice per period. On the paper's field string
    (10 modes, highest 3.09 Hz) that is 0.16 s; below it the error of the severity grows
    smoothly with the square of the step (below 0.01 % at 20 ms, see the convergence table of
    docs/validation.md). ``default_dt`` is the step when none is asked for; ``dt = "auto"``
    measures the largest accurate one (:func:`drillid.simulate.convergence.choose_step`).
    """

    name = "exponential"
    description = (
        "exact modal propagation (matrix exponential, first-order hold of the bit torque), "
        "torque implicit at the end of the step"
    )
    default_dt = 0.005

    def n_scheme_constants(self, modes: int) -> int:
        # Per mode: E (4), Gamma_a (2), Gamma_b (2).
        return 8 * modes

    @staticmethod
    def mode_matrices(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, ...]:
        """E = exp(A dt) and the first-order-hold input vectors (Gamma_a, Gamma_b)."""
        # Copies: the cached arrays must not be changed by a caller.
        return tuple(m.copy() for m in _mode_matrices(float(omega), float(zeta), float(dt)))

    def numeric(self, model: ReducedModel, dt: float) -> tuple[np.ndarray, float, float]:
        m = model.modes
        propagators = np.zeros((m, 4))
        gamma_a = np.zeros((m, 2))
        gamma_b = np.zeros((m, 2))
        for i, (omega, zeta) in enumerate(zip(model.omega_rad_s, model.damping, strict=True)):
            e, ga, gb = self.mode_matrices(omega, zeta, dt)
            propagators[i] = e.ravel()
            gamma_a[i], gamma_b[i] = ga, gb
        phi, omega, zeta = model.bit_shape, model.omega_rad_s, model.damping
        c_w = float(np.sum(phi**2 * gamma_b[:, 1]))
        response = 1 - omega**2 * gamma_b[:, 0] - 2 * zeta * omega * gamma_b[:, 1]
        c_a = float(np.sum(phi**2 * response))
        extra = np.concatenate([propagators.T.ravel(), gamma_a.T.ravel(), gamma_b.T.ravel()])
        return extra, c_w, c_a

    def _blocks(self, c, modes):
        s = self.scheme_constants(c, modes)
        e = [s[k * modes : (k + 1) * modes] for k in range(4)]
        ga = [s[(4 + k) * modes : (5 + k) * modes] for k in range(2)]
        gb = [s[(6 + k) * modes : (7 + k) * modes] for k in range(2)]
        return e, ga, gb

    def predictor(self, x, t_prev, z_prev, z_next, c, modes):
        _, _, phi, r = self.modal_block(c, modes)
        e, ga, gb = self._blocks(c, modes)
        q, p = x[:modes], x[modes:]
        force_prev = phi * t_prev + r * z_prev[Z_OMEGA_DOT]
        force_next_known = r * z_next[Z_OMEGA_DOT]
        q_hat = e[0] * q + e[1] * p + ga[0] * force_prev + gb[0] * force_next_known
        p_hat = e[2] * q + e[3] * p + ga[1] * force_prev + gb[1] * force_next_known
        w_star = z_next[Z_OMEGA] + ca.dot(phi, p_hat)
        a_star = self.acceleration_star(q_hat, p_hat, z_next, c, modes)
        return ca.vertcat(q_hat, p_hat), w_star, a_star

    def updater(self, xhat, torque, z_next, c, modes):
        _, _, phi, _ = self.modal_block(c, modes)
        _, _, gb = self._blocks(c, modes)
        return xhat + ca.vertcat(gb[0] * phi, gb[1] * phi) * torque


class PaperScheme(Scheme):
    """The paper's modified (semi-implicit) Euler scheme at dt = 0.512 ms, torque implicit.

    Velocities first, with the modal acceleration at the new torque, then positions with the new
    velocities (Euler-Cromer):

        q''_{n+1} = -omega^2 q_n - 2 zeta omega q'_n + phi T_{n+1} + r Omega'_{n+1}
        q'_{n+1}  = q'_n + dt q''_{n+1}
        q_{n+1}   = q_n + dt q'_{n+1}

    The bit speed and acceleration at ``t_{n+1}`` both depend on ``T_{n+1}``, which is solved
    consistently (the paper's Algorithm 1 leaves this loop open). Treating the stiff Coulomb
    term implicitly keeps the stuck bit from chattering.

    Step limit: the modal stiffness and damping are explicit. For one mode the step maps
    ``(q, q')`` by a matrix with determinant ``1 - 2 zeta x`` and trace ``2 - x^2 - 2 zeta x``,
    ``x = omega dt``; its eigenvalues stay inside the unit circle (Jury's conditions) while
    ``x^2 + 4 zeta x < 4``, that is ``omega dt < 2 (sqrt(1 + zeta^2) - zeta)``. This is
    stricter than the sampling limit (``omega dt < pi``), so it sets the step limit: about
    ``T / pi`` of the highest retained mode, 0.10 s on the paper's field string, where the
    default is 0.512 ms. A step beyond it makes the fastest mode grow without bound.
    """

    name = "paper"
    description = "modified (semi-implicit) Euler of the paper, dt = 0.512 ms, torque implicit"
    default_dt = 0.512e-3
    # Run at the paper's own step: this scheme exists to reproduce the paper's numerics.
    step_by_accuracy = False

    def n_scheme_constants(self, modes: int) -> int:
        return 1  # dt

    def step_limit(self, model: ReducedModel) -> StepLimit:
        """Stability of the explicit modal update, ``omega dt < 2 (sqrt(1 + zeta^2) - zeta)``,
        for every retained mode; the smallest bound wins (see the class docstring)."""
        omega, zeta = model.omega_rad_s, model.damping
        bounds = 2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / omega
        index = int(np.argmin(bounds))
        return StepLimit(
            dt_s=float(bounds[index]), mode=index + 1,
            frequency_hz=float(omega[index]) / (2 * math.pi),
            rule="the explicit modal update is stable only while omega dt < "
                 "2 (sqrt(1 + zeta^2) - zeta) for every retained mode (about T / pi)",
        )

    def numeric(self, model: ReducedModel, dt: float) -> tuple[np.ndarray, float, float]:
        phi2 = float(model.bit_shape @ model.bit_shape)
        return np.array([dt]), dt * phi2, phi2

    def _acceleration_known(self, q, p, z, c, modes):
        omega, zeta, _, r = self.modal_block(c, modes)
        return -(omega**2) * q - 2 * zeta * omega * p + r * z[Z_OMEGA_DOT]

    def predictor(self, x, t_prev, z_prev, z_next, c, modes):
        _, _, phi, _ = self.modal_block(c, modes)
        dt = self.scheme_constants(c, modes)[0]
        q, p = x[:modes], x[modes : 2 * modes]
        modal_acc = self._acceleration_known(q, p, z_next, c, modes)
        p_hat = p + dt * modal_acc
        q_hat = q + dt * p_hat
        w_star = z_next[Z_OMEGA] + ca.dot(phi, p_hat)
        a_star = z_next[Z_OMEGA_DOT] + ca.dot(phi, modal_acc)
        return ca.vertcat(q_hat, p_hat, x[2 * modes :]), w_star, a_star

    def updater(self, xhat, torque, z_next, c, modes):
        _, _, phi, _ = self.modal_block(c, modes)
        dt = self.scheme_constants(c, modes)[0]
        increment = ca.vertcat(dt * dt * phi, dt * phi) * torque
        return xhat[: 2 * modes] + increment


class LaggedPaperScheme(PaperScheme):
    """The paper's scheme with the bit acceleration taken from the previous step.

    Kept to show the artefact this produces: the torque then jumps between the ``1 + beta1`` and
    ``1 - beta1`` branches from one step to the next. Do not use it for results.
    """

    name = "paper-lagged"
    description = "paper's scheme with the previous step's acceleration (artefact demonstration)"

    def n_state(self, modes: int) -> int:
        return 2 * modes + 1  # the previous step's bit acceleration

    def numeric(self, model: ReducedModel, dt: float) -> tuple[np.ndarray, float, float]:
        extra, c_w, _ = super().numeric(model, dt)
        return extra, c_w, 0.0

    def predictor(self, x, t_prev, z_prev, z_next, c, modes):
        xhat, w_star, a_star_true = super().predictor(x, t_prev, z_prev, z_next, c, modes)
        # Carry the torque-free part of this step's true acceleration in the extra slot; the
        # law sees the previous step's acceleration instead (c_a = 0).
        return ca.vertcat(xhat[: 2 * modes], a_star_true), w_star, x[2 * modes]

    def updater(self, xhat, torque, z_next, c, modes):
        moved = super().updater(xhat, torque, z_next, c, modes)
        return ca.vertcat(moved, xhat[2 * modes] + c[self.C_A0] * torque)


class DrivenExponentialScheme(ExponentialScheme):
    """The exponential scheme for a string with a top drive: the closed loop propagated exactly.

    The string and its drive form one linear system ``x' = A x + B u``, ``u = [T, Omega']``
    (:class:`~drillid.model.drives.system.DrivenSystem`), coupled through the drive's
    controller, so its modes are no longer the string's: the step propagates the whole state
    with ``E = exp(A dt)`` and the first-order hold of ``u``, exactly as the clamped scheme
    does mode by mode, and the bit torque stays implicit at the end of the step. One compiled
    library serves every drive and tuning with the same number of states (the matrices are
    run-time constants).

    Step limit: the sampling rule of :meth:`Scheme.step_limit` on the fastest mode of the
    closed loop, ``dt <= pi / max |lambda(A)|``.
    """

    def __init__(self, system) -> None:
        self.system = system

    def n_state(self, modes: int) -> int:
        return self.system.n_state

    def n_model_constants(self, modes: int) -> int:
        return 0

    def n_scheme_constants(self, modes: int) -> int:
        n = self.system.n_state
        # E (n^2), the hold matrices (2 x 2n), then the rows: bit speed, bit acceleration,
        # top speed, top torque, motor torque (n each) and the input terms of the
        # acceleration, the top torque and the motor torque (2 each).
        return n * n + 9 * n + 6

    @staticmethod
    def hold_matrices(a_matrix: np.ndarray, b_matrix: np.ndarray, dt: float):
        """E = exp(A dt) and the first-order-hold matrices (Gamma_a, Gamma_b) of the inputs."""
        n, inputs = b_matrix.shape
        augmented = np.zeros((n + 2 * inputs, n + 2 * inputs))
        augmented[:n, :n] = a_matrix * dt
        augmented[:n, n : n + inputs] = b_matrix * dt
        augmented[n : n + inputs, n + inputs :] = np.eye(inputs)
        exponential = scipy.linalg.expm(augmented)
        gamma_0 = exponential[:n, n : n + inputs]
        gamma_1 = exponential[:n, n + inputs :]
        return exponential[:n, :n], gamma_0 - gamma_1, gamma_1

    def constants(self, model: ReducedModel, dt: float) -> np.ndarray:
        self.check_dt(dt)
        system = self.system
        propagator, gamma_a, gamma_b = self.hold_matrices(system.a_matrix, system.b_matrix, dt)
        speed, _ = system.bit_speed
        acceleration_x, acceleration_u = system.bit_acceleration
        c_w = float(speed @ gamma_b[:, 0])
        c_a = float(acceleration_x @ gamma_b[:, 0] + acceleration_u[0])
        return np.concatenate([
            [c_w, c_a, acceleration_u[0]],
            propagator.ravel(order="F"), gamma_a.ravel(order="F"), gamma_b.ravel(order="F"),
            speed, acceleration_x, acceleration_u,
            system.top_speed[0], system.top_torque[0], system.top_torque[1],
            system.motor_torque[0], system.motor_torque[1],
        ])

    def step_limit(self, model: ReducedModel) -> StepLimit:
        """The sampling rule on the fastest oscillation of the closed loop, ``dt <= pi /
        max Im(lambda)``. A real (non-oscillating) mode, such as a stiff speed loop's fast
        pole, is propagated exactly and follows the held torque without aliasing: it sets no
        limit."""
        frequencies = np.sort(np.abs(self.system.eigenvalues.imag))
        fastest = float(frequencies[-1])
        return StepLimit(
            dt_s=math.pi / fastest, mode=int(np.sum(frequencies > 1e-9) // 2),
            frequency_hz=fastest / (2 * math.pi),
            rule="a fixed step must sample every oscillating mode of the string with its drive "
                 "at least twice per period (dt <= pi / max Im(lambda))",
        )

    def _blocks(self, c, modes):
        n = self.system.n_state
        s = self.scheme_constants(c, modes)
        offset = 0

        def take(rows, columns=1):
            nonlocal offset
            block = s[offset : offset + rows * columns]
            offset += rows * columns
            return ca.reshape(block, rows, columns) if columns > 1 else block

        blocks = {"E": take(n, n), "Ga": take(n, 2), "Gb": take(n, 2), "speed": take(n),
                  "acceleration": take(n), "acceleration_u": take(2), "top_speed": take(n),
                  "top_torque": take(n), "top_torque_u": take(2), "motor": take(n),
                  "motor_u": take(2)}
        return blocks

    def start_outputs(self, x, z, c, modes):
        b = self._blocks(c, modes)
        w = z[Z_OMEGA] + ca.dot(b["speed"], x)
        a = z[Z_OMEGA_DOT] * (1 + b["acceleration_u"][1]) + ca.dot(b["acceleration"], x)
        return w, a

    def predictor(self, x, t_prev, z_prev, z_next, c, modes):
        b = self._blocks(c, modes)
        u_prev = ca.vertcat(t_prev, z_prev[Z_OMEGA_DOT])
        xhat = ca.mtimes(b["E"], x) + ca.mtimes(b["Ga"], u_prev) + b["Gb"][:, 1] * z_next[
            Z_OMEGA_DOT]
        w_star, a_star = self.start_outputs(xhat, z_next, c, modes)
        return xhat, w_star, a_star

    def updater(self, xhat, torque, z_next, c, modes):
        return xhat + self._blocks(c, modes)["Gb"][:, 0] * torque

    def observer(self, x, torque, z, c, modes):
        b = self._blocks(c, modes)
        motor = (ca.dot(b["motor"], x) + b["motor_u"][0] * torque
                 + b["motor_u"][1] * z[Z_OMEGA_DOT])
        top_torque = (ca.dot(b["top_torque"], x) + b["top_torque_u"][0] * torque
                      + b["top_torque_u"][1] * z[Z_OMEGA_DOT])
        return ca.vertcat(z[Z_OMEGA] + ca.dot(b["top_speed"], x), top_torque, motor)


SCHEMES: dict[str, type[Scheme]] = {
    scheme.name: scheme for scheme in (ExponentialScheme, PaperScheme, LaggedPaperScheme)
}
DEFAULT_SCHEME = "exponential"


def get_scheme(name: str) -> Scheme:
    try:
        return SCHEMES[name]()
    except KeyError:
        raise ConfigError(
            f"unknown scheme {name!r}; choose one of {', '.join(sorted(SCHEMES))}"
        ) from None
