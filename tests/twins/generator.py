"""Twin-record generator: the paper's field drill string and what a downhole sensor records.

The model follows the paper text (sections 2-4) and nothing else:

* a torsional bar, Eq. (1), discretised with linear finite elements (90 drill-pipe and 10 BHA
  elements, Table 1), written in the frame that rotates with the top drive, Eq. (4)-(5), so the
  top node is fixed and the bit end is free with the bit torque as the only load;
* reduced on its first ``m`` mass-normalised modes, Eq. (7)-(10), with diagonal modal damping
  (0.005, 0.03, 0.03, then 0.005) and the whole string at rest in the ground frame at ``t = 0``;
* the hysteretic bit-rock law, Eq. (11)-(12), multiplied by ``1 + eta(t)``, Eq. (13), with
  ``eta`` a centred stationary Gaussian process of one-sided PSD Eq. (15);
* the stick-slip severity factor, Eq. (16).

Numerical scheme (and why)
--------------------------
The modes are linear and decoupled, so each one is advanced with its *exact* discrete
propagator (matrix exponential) for a force held constant over the step. The bit torque is the
only nonlinearity and it is stiff: the Coulomb term ``tanh(938 w)`` has a slope of about
3.3e6 N m s/rad, and through the bit's modal mobility ``c = sum_i phi_i(bit)^2`` it gives a
time constant of about 5e-5 s with 10 modes (``c`` = 0.0066 /(kg m^2), and it grows with the
number of modes), far below any affordable explicit step. The hysteresis term closes an
algebraic loop (the torque depends on the bit acceleration, which depends on the torque) with a
gain ``c * dT/da`` of 60-100 with 10 modes; a lagged acceleration makes the torque chatter
between the two branches. Both are therefore handled implicitly: the force over a step
is the torque at the *end* of the step, found by solving the scalar equation
``T = law(w(T), a(T))`` with a safeguarded Newton iteration (analytic derivative, bisection
inside an a-priori bracket). ``w(T)`` and ``a(T)`` are affine in ``T`` because the propagator is
linear, which makes the solve cheap. The scheme is first order in the force but L-stable in the
stiff stick phases (no ringing, the bit rests at ``|w| < 1e-3`` rad/s); the linear part has no
discretisation error at all.

Measured convergence (paper law, Omega = 12.6 rad/s, eta = 0, steady state 120-200 s):

======  =========  =======  ========
modes   dt (ms)    gamma    period s
======  =========  =======  ========
10      2.5        1.00786  9.0587
10      1.0        1.00728  9.0586
10      0.5        1.00710  9.0586
10      0.25       1.00701  9.0586
5       1.0        1.00823  9.0619
20      1.0        1.00712  9.0519
40      1.0        1.00785  9.0482
40      0.5        1.00689  9.0478
======  =========  =======  ========

The gamma error is first order in dt (about 0.035 % at 1 ms with 10 modes), the period is
converged to 1e-5; the default step is therefore 1 ms (it divides the 50 Hz and the 200 Hz
sample periods). ``tests/twins/test_generator.py`` checks these against the references
(gamma 1.007, period 9.07 s).

The generator imports only NumPy, SciPy and pandas and shares no code with ``drillid``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pickle
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.fft
import scipy.linalg
import scipy.ndimage
import scipy.signal

# ---------------------------------------------------------------------------------------------
# Constants from the paper
# ---------------------------------------------------------------------------------------------

#: Table 1: (length m, inner radius m, outer radius m, number of finite elements).
PIPE = (4733.6, 0.0595, 0.070, 90)
BHA = (466.45, 0.0363, 0.0803, 10)
YOUNG_PA = 220e9
POISSON = 0.29
DENSITY_KG_M3 = 7800.0
SHEAR_PA = YOUNG_PA / (2.0 * (1.0 + POISSON))

#: Eq. (11)-(12) with the values printed in the paper (b0 < 0: the torque acting on the string).
PAPER_LAW: dict[str, float] = {
    "b0": -3478.0,
    "b1": 938.0,
    "b2": 2.56,
    "b3": 0.38,
    "b4": 0.78,
    "b5": 1.1,
    "beta1": 0.14,
    "beta2": 10.6,
}

#: A velocity-weakening member of the same family (Eq. 11-12) in which every cycle at 12.6 rad/s
#: has a full stick phase. b0, b1, b4, b5, beta1 and beta2 are the paper's; b3 is raised from
#: 0.38 to 300 so the speed term peaks at 0.0126 rad/s instead of 5.4 rad/s (velocity weakening
#: over the whole slip range), and b2 = 150 makes the speed term 1.44 at that peak (breakaway
#: torque up to 3478 (1 + 1.44 (1 + beta1)) = 9.2 kN m).
#: Measured (dt = 1 ms, 10 modes): deterministic limit cycle gamma = 1.234, period 8.02 s, stick
#: (|w| < 1e-3 rad/s) 1.15-1.17 s per cycle, torque 0.19-9.2 kN m, no backward rotation; with
#: eta over 600 s (seeds 0, 1): 73 cycles, period 8.11 +- 0.06 s, stick 0.92-1.38 s (mean
#: 1.16 s) in every cycle, gamma 1.30-1.31, torque -1.5 to 9.5 kN m (negative while stuck: the
#: string unwinds past zero and static friction holds the bit). The price: the speed term is
#: small in the slip phase (0.2-0.5), so the hysteresis there is +-100-250 N m, not +-1.3 kN m
#: as with the printed law.
FULL_STICK_LAW: dict[str, float] = {
    "b0": -3478.0,
    "b1": 938.0,
    "b2": 150.0,
    "b3": 300.0,
    "b4": 0.78,
    "b5": 1.1,
    "beta1": 0.14,
    "beta2": 10.6,
}

REGIME_LAWS: dict[str, dict[str, float]] = {"paper": PAPER_LAW, "full_stick": FULL_STICK_LAW}

#: Eq. (15), natural logarithms, S in 1/Hz.
PAPER_PSD: dict[str, float] = {"f0": 0.27, "A0": -7.6, "a": -3.13, "b": -11.67}

#: Section 4.1: modal damping ratios (mode 1, modes 2-3, all the others).
DAMPING_FIRST, DAMPING_SECOND_THIRD, DAMPING_OTHERS = 0.005, 0.03, 0.005

CANONICAL_COLUMNS: tuple[str, ...] = (
    "time_s",
    "bit_speed_rad_s",
    "torque_on_bit_Nm",
    "top_speed_rad_s",
    "wob_N",
    "depth_m",
)

#: Largest integration step used when ``dt_s`` is not given (see the convergence table in the
#: module docstring: gamma is within 0.04 % of its dt -> 0 limit at this step).
DEFAULT_MAX_DT_S = 1e-3

_LAW_KEYS = tuple(PAPER_LAW)
_PSD_KEYS = tuple(PAPER_PSD)
_SMOOTHINGS = ("none", "moving_average", "lowpass")
_CACHE_ENV = "DRILLID_TWIN_CACHE"

TorqueModifier = Callable[[Mapping[str, float]], tuple[float, float]]
MeasurementModifier = Callable[[np.ndarray, dict[str, np.ndarray]], dict[str, np.ndarray]]


# ---------------------------------------------------------------------------------------------
# String: finite elements and modes
# ---------------------------------------------------------------------------------------------


def string_matrices(n_pipe: int = PIPE[3], n_bha: int = BHA[3]) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass matrices of the torsional bar in the rotating frame.

    Parameters
    ----------
    n_pipe, n_bha
        Number of linear elements in the drill pipe and in the BHA.

    Returns
    -------
    K, M
        ``(n, n)`` matrices with the top node removed (it is fixed in the rotating frame,
        Eq. 4-5); the last degree of freedom is the bit.
    """
    n_nodes = n_pipe + n_bha + 1
    k_full = np.zeros((n_nodes, n_nodes))
    m_full = np.zeros((n_nodes, n_nodes))
    element = 0
    for (length, r_in, r_out, _), count in ((PIPE, n_pipe), (BHA, n_bha)):
        polar = 0.5 * math.pi * (r_out**4 - r_in**4)
        le = length / count
        # Linear shape functions: exact element stiffness and the consistent mass matrix.
        ke = SHEAR_PA * polar / le * np.array([[1.0, -1.0], [-1.0, 1.0]])
        me = DENSITY_KG_M3 * polar * le / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
        for _ in range(count):
            sl = slice(element, element + 2)
            k_full[sl, sl] += ke
            m_full[sl, sl] += me
            element += 1
    return k_full[1:, 1:], m_full[1:, 1:]


def modal_damping(n_modes: int) -> np.ndarray:
    """Modal damping ratios of section 4.1 for the first ``n_modes`` modes."""
    zeta = np.full(n_modes, DAMPING_OTHERS)
    zeta[:1] = DAMPING_FIRST
    zeta[1:3] = DAMPING_SECOND_THIRD
    return zeta


@dataclass(frozen=True)
class StringModes:
    """Reduced-order model data of Eq. (7)-(10).

    Attributes
    ----------
    omega
        Natural circular frequencies, rad/s.
    zeta
        Modal damping ratios.
    phi_bit
        Bit component of each mass-normalised mode (sign chosen positive).
    v0_per_omega
        Modal initial velocity per unit top speed, ``-Phi^T M 1`` (Eq. 10 with
        ``Phi^T M Phi = I``).
    """

    omega: np.ndarray
    zeta: np.ndarray
    phi_bit: np.ndarray
    v0_per_omega: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies in Hz."""
        return self.omega / (2.0 * math.pi)

    @property
    def bit_mobility(self) -> float:
        """``c = sum_i phi_i(bit)^2``: bit acceleration per unit bit torque, 1/(kg m^2)."""
        return float(np.sum(self.phi_bit**2))


def string_modes(n_modes: int = 10) -> StringModes:
    """First ``n_modes`` mass-normalised elastic modes of the paper's string.

    Parameters
    ----------
    n_modes
        Number of modes kept (1 to 100).

    Returns
    -------
    StringModes
    """
    k_mat, m_mat = string_matrices()
    if not 1 <= n_modes <= k_mat.shape[0]:
        raise ValueError(f"n_modes must be in 1..{k_mat.shape[0]}, got {n_modes}")
    lam, phi = scipy.linalg.eigh(k_mat, m_mat, subset_by_index=[0, n_modes - 1])
    # eigh normalises to Phi^T M Phi = I (mass-normalised, Eq. 7); fix the arbitrary sign.
    phi = phi * np.sign(phi[-1])
    v0 = -(phi.T @ (m_mat @ np.ones(k_mat.shape[0])))
    return StringModes(
        omega=np.sqrt(lam),
        zeta=modal_damping(n_modes),
        phi_bit=phi[-1].copy(),
        v0_per_omega=v0,
    )


def natural_frequencies(n: int = 5) -> np.ndarray:
    """First ``n`` natural frequencies of the string, Hz (paper: 0.13, 0.42, 0.74, 1.07, 1.41)."""
    return string_modes(n).frequencies_hz


# ---------------------------------------------------------------------------------------------
# Bit-rock law and the stochastic process eta
# ---------------------------------------------------------------------------------------------


def law_values(regime: str = "paper", overrides: Mapping[str, float] | None = None) -> dict:
    """Law parameters of a regime with optional overrides (keys b0..b5, beta1, beta2)."""
    if regime not in REGIME_LAWS:
        raise ValueError(f"regime must be one of {sorted(REGIME_LAWS)}, got {regime!r}")
    values = dict(REGIME_LAWS[regime])
    for key, value in (overrides or {}).items():
        if key not in values:
            raise KeyError(f"unknown law parameter {key!r}; expected one of {_LAW_KEYS}")
        values[key] = float(value)
    return values


def _speed_term(w: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
    """``b2 w^b4 / (1 + b3 w^b5)`` for ``w > 0`` and 0 otherwise (the law is defined for w > 0)."""
    wp = np.where(w > 0.0, w, 0.0)
    s = values["b2"] * wp ** values["b4"] / (1.0 + values["b3"] * wp ** values["b5"])
    return np.where(w > 0.0, s, 0.0)


def law_torque(
    w: np.ndarray | float,
    a: np.ndarray | float,
    values: Mapping[str, float] | None = None,
    eta: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Torque on bit of Eq. (11)-(13), as a sensor reports it (resisting torque, N m).

    ``tob = -b0 (tanh(b1 w) + s(w) (1 + beta1 tanh(beta2 a))) (1 + eta)`` with
    ``s(w) = b2 w^b4 / (1 + b3 w^b5)`` for ``w > 0`` and ``s = 0`` for ``w <= 0``. It is positive
    for a bit turning forwards; the string receives ``-tob``.

    Parameters
    ----------
    w
        Bit speed, rad/s.
    a
        Bit acceleration, rad/s^2.
    values
        Law parameters (``PAPER_LAW`` when omitted).
    eta
        Multiplicative fluctuation, Eq. (13).

    Returns
    -------
    numpy.ndarray
        Torque on bit, N m.
    """
    p = PAPER_LAW if values is None else values
    w = np.asarray(w, dtype=float)
    a = np.asarray(a, dtype=float)
    s = _speed_term(w, p)
    hyst = 1.0 + p["beta1"] * np.tanh(p["beta2"] * a)
    return -p["b0"] * (np.tanh(p["b1"] * w) + s * hyst) * (1.0 + np.asarray(eta, dtype=float))


def _speed_term_peak(values: Mapping[str, float]) -> float:
    """Maximum over ``w > 0`` of the speed term (used for the a-priori bracket of the solve)."""
    b2, b3, b4, b5 = (values[k] for k in ("b2", "b3", "b4", "b5"))
    if b3 > 0.0 and b5 > b4:
        w_peak = (b4 / (b3 * (b5 - b4))) ** (1.0 / b5)
        return float(b2 * w_peak**b4 / (1.0 + b3 * w_peak**b5))
    # Outside the paper's 0 < b4 < b5 the term may grow: bound it numerically on the speed
    # range a drill string can reach.
    grid = np.linspace(0.0, 500.0, 200001)[1:]
    return float(np.max(_speed_term(grid, values)))


def eta_psd(f: np.ndarray | float, psd: Mapping[str, float] | None = None) -> np.ndarray:
    """One-sided PSD of ``eta``, Eq. (15): ``log S = A0`` below ``f0``, ``a log f + b`` above.

    Parameters
    ----------
    f
        Frequency, Hz (non-negative).
    psd
        Parameters ``f0, A0, a, b`` (``PAPER_PSD`` when omitted); natural logarithms.

    Returns
    -------
    numpy.ndarray
        ``S(f)`` in 1/Hz.
    """
    p = PAPER_PSD if psd is None else psd
    f = np.asarray(f, dtype=float)
    with np.errstate(divide="ignore"):
        high = np.exp(p["a"] * np.log(np.where(f > 0.0, f, 1.0)) + p["b"])
    return np.where(f < p["f0"], math.exp(p["A0"]), high)


def eta_variance(psd: Mapping[str, float] | None = None, eta_scale: float = 1.0) -> float:
    """Variance of ``eta``: the integral of Eq. (15) over ``f > 0`` (needs ``a < -1``)."""
    p = PAPER_PSD if psd is None else psd
    if p["a"] >= -1.0:
        raise ValueError("the PSD tail must decay faster than 1/f (a < -1) for a finite variance")
    low = math.exp(p["A0"]) * p["f0"]
    tail = math.exp(p["b"]) * p["f0"] ** (p["a"] + 1.0) / (-(p["a"] + 1.0))
    return float((low + tail) * eta_scale**2)


def synthesize_eta(
    duration_s: float,
    dt_s: float,
    rng: np.random.Generator,
    psd: Mapping[str, float] | None = None,
    eta_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """One realisation of ``eta`` by the spectral (random Fourier coefficient) method.

    Every Fourier coefficient of a record of ``n`` samples is an independent complex Gaussian
    whose real and imaginary parts have variance ``S(f_k) df`` so that the process variance is
    ``sum_k S(f_k) df``, the Riemann sum of the PSD integral on the record's frequency grid. The
    mean (``f = 0``) bin is zero: the process is centred. The record is periodic with period
    ``n dt`` >= ``duration_s`` and is Gaussian and stationary by construction.

    Parameters
    ----------
    duration_s
        Minimum length of the record, s.
    dt_s
        Sample spacing of the synthesis grid, s.
    rng
        Random generator.
    psd
        Eq. (15) parameters (``PAPER_PSD`` when omitted).
    eta_scale
        Multiplies the standard deviation.

    Returns
    -------
    t, eta
        Sample times (from 0, spacing ``dt_s``) and values; ``len >= duration_s / dt_s + 1``.
    """
    n = scipy.fft.next_fast_len(int(math.ceil(duration_s / dt_s)) + 1, real=True)
    f = scipy.fft.rfftfreq(n, dt_s)
    df = 1.0 / (n * dt_s)
    amplitude = np.sqrt(eta_psd(f, psd) * df) * eta_scale
    amplitude[0] = 0.0
    coeff = rng.standard_normal(f.size) - 1j * rng.standard_normal(f.size)
    # irfft(X)[j] = (1/n) (X_0 + 2 sum_k Re(X_k e^{2 pi i k j / n}) [+ X_{n/2} (-1)^j]): with
    # X_k = (n/2) c_k (A_k - i B_k) each bin contributes c_k (A_k cos + B_k sin), variance c_k^2.
    spectrum = 0.5 * n * amplitude * coeff
    if n % 2 == 0:
        # The Nyquist bin is real and enters once: X = n c A gives c A (-1)^j, variance c^2.
        spectrum[-1] = n * amplitude[-1] * coeff[-1].real
    eta = scipy.fft.irfft(spectrum, n)
    return np.arange(n) * dt_s, eta


def severity_factor(bit_speed: np.ndarray, omega_rad_s: float) -> float:
    """Stick-slip severity factor Eq. (16): ``(w_max - w_min) / (2 Omega)``."""
    w = np.asarray(bit_speed, dtype=float)
    return float((w.max() - w.min()) / (2.0 * omega_rad_s))


# ---------------------------------------------------------------------------------------------
# Integrator
# ---------------------------------------------------------------------------------------------


def _propagator(modes: StringModes, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discrete propagator of the modal equations for a force held over one step.

    Mode ``i``: ``q'' + 2 zeta w q' + w^2 q = phi_i(bit) F``. Returns ``P`` (block diagonal,
    state ``[q_1, v_1, q_2, v_2, ...]``) and ``r`` so that ``x(t + dt) = P x(t) + r F``.
    """
    m = modes.omega.size
    p_mat = np.zeros((2 * m, 2 * m))
    r_vec = np.zeros(2 * m)
    for i in range(m):
        aug = np.zeros((3, 3))
        aug[0, 1] = 1.0
        aug[1, 0] = -(modes.omega[i] ** 2)
        aug[1, 1] = -2.0 * modes.zeta[i] * modes.omega[i]
        aug[1, 2] = modes.phi_bit[i]
        # expm of the augmented matrix gives both the propagator and the zero-order-hold input.
        ex = scipy.linalg.expm(aug * dt_s)
        p_mat[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = ex[:2, :2]
        r_vec[2 * i : 2 * i + 2] = ex[:2, 2]
    return p_mat, r_vec


@dataclass
class _Trajectory:
    """Noise-free signals at the output instants."""

    time_s: np.ndarray
    bit_speed: np.ndarray
    bit_accel: np.ndarray
    torque: np.ndarray
    angle: np.ndarray


def _integrate(
    omega: float,
    modes: StringModes,
    law: Mapping[str, float],
    dt_s: float,
    n_out: int,
    every: int,
    k0_steps: list[float],
    modifier: TorqueModifier | None = None,
    t_offset_s: float = 0.0,
    wob_steps: list[float] | None = None,
    depth_steps: list[float] | None = None,
) -> _Trajectory:
    """Advance the reduced model and return the signals every ``every`` steps.

    Parameters
    ----------
    omega
        Top-drive speed, rad/s.
    modes
        Reduced-order model.
    law
        Law parameters.
    dt_s
        Integration step, s.
    n_out
        Number of output instants (the first is ``t = 0``).
    every
        Steps between two outputs.
    k0_steps
        ``-b0 (1 + eta(t_n))`` at every step instant ``t_n = n dt`` (``n = 0..``).
    modifier
        Optional torque modifier (see ``TwinSpec``).
    t_offset_s
        Subtracted from the simulation time to give the time passed to the modifier.
    wob_steps, depth_steps
        True WOB and depth at every step instant (only read when ``modifier`` is given).

    Returns
    -------
    _Trajectory
    """
    m = modes.omega.size
    n2 = 2 * m
    p_mat, r_vec = _propagator(modes, dt_s)
    phi = modes.phi_bit
    # Output rows: relative bit speed sum_i phi_i v_i and the force-free bit acceleration
    # sum_i phi_i (-w_i^2 q_i - 2 zeta_i w_i v_i).
    c_w = np.zeros(n2)
    c_w[1::2] = phi
    c_a = np.zeros(n2)
    c_a[0::2] = -phi * modes.omega**2
    c_a[1::2] = -phi * 2.0 * modes.zeta * modes.omega
    mobility = modes.bit_mobility
    # One matrix-vector product per step gives the next free state and both bit outputs:
    # u_n = [x_free(t_n), F_n] -> [x_free(t_{n+1}), w_free(t_{n+1}), a_free(t_{n+1})].
    pr = np.column_stack([p_mat, p_mat @ r_vec])
    q_mat = np.ascontiguousarray(np.vstack([pr, c_w @ pr, c_a @ pr]))
    # w(t_{n+1}) = Omega + w_free - kw T and a(t_{n+1}) = a_free - ka T for a torque on bit T
    # (the string receives F = -T): both affine in T, which makes the implicit solve scalar.
    kw = float(c_w @ r_vec)
    ka = float(c_a @ r_vec) + mobility

    b1, b2, b3, b4, b5 = (float(law[k]) for k in ("b1", "b2", "b3", "b4", "b5"))
    be1, be2 = float(law["beta1"]), float(law["beta2"])
    k0_max = max(abs(k) for k in k0_steps)
    # |law| <= k0 (1 + s_max (1 + beta1)) for any w, a: a bracket that always holds without a
    # modifier (r(-bound) < 0 < r(bound)). With a modifier the bracket starts open.
    bound = 1.01 * k0_max * (1.0 + _speed_term_peak(law) * (1.0 + be1)) + 1.0
    # ~0.1 N m on the last Newton step; the error left after it is quadratic in that step
    # (< 0.01 N m on the tanh shoulders), far below any sensor noise.
    tol = 1e-5 * bound
    fd_step = 1.0  # N m, forward difference of the modifier in T
    max_iter = 200

    buf_a = np.zeros(n2 + 2)
    buf_b = np.zeros(n2 + 2)
    buf_a[1:n2:2] = modes.v0_per_omega * omega  # q(0) = 0, v(0) = -Omega Phi^T M 1 (Eq. 10)
    buf_a[n2] = 0.0  # the initial state is given: no force is applied before t = 0
    u_cur, u_nxt = buf_a[: n2 + 1], buf_b[: n2 + 1]
    y_cur, y_nxt = buf_a, buf_b
    dot = np.dot
    tanh = math.tanh
    inf = math.inf

    out_w = [0.0] * n_out
    out_a = [0.0] * n_out
    out_t = [0.0] * n_out
    out_ang = [0.0] * n_out

    def solve(
        wf: float,
        af: float,
        kwi: float,
        kai: float,
        k0: float,
        guess: float,
        n: int,
        ang0: float,
        w0: float,
    ) -> float:
        """Safeguarded Newton for T = law(wf - kwi T, af - kai T) (the slow, general path)."""
        lo, hi = (-bound, bound) if modifier is None else (-inf, inf)
        t_val = min(max(guess, -bound), bound)
        dx = dx_old = 4.0 * bound
        for it in range(max_iter):
            w = wf - kwi * t_val
            a = af - kai * t_val
            tw = tanh(b1 * w)
            ta = tanh(be2 * a)
            h = 1.0 + be1 * ta
            if w > 0.0:
                wb5 = w**b5
                den = 1.0 + b3 * wb5
                s = b2 * w**b4 / den
                ds = s * (b4 - b3 * b5 * wb5 / den) / w
            else:
                s = ds = 0.0
            lawv = k0 * (tw + s * h)
            dlaw = k0 * (
                kwi * (b1 * (1.0 - tw * tw) + ds * h) + kai * s * be1 * be2 * (1.0 - ta * ta)
            )
            if modifier is None:
                r = t_val - lawv
                dr = 1.0 + dlaw
            else:
                fac, ext = _call_modifier(modifier, n, w, a, ang0, w0)
                r = t_val - (lawv * fac + ext)
                dr = 1.0 + dlaw * fac
                if it:
                    # The modifier's own derivative (forward difference) only from the second
                    # iterate: with the extrapolated guess the first step is usually already
                    # below the tolerance, and the derivative only sets the convergence rate.
                    fac2, ext2 = _call_modifier(
                        modifier, n, w - kwi * fd_step, a - kai * fd_step, ang0, w0
                    )
                    dr -= (lawv * (fac2 - fac) + (ext2 - ext)) / fd_step
            if r > 0.0:
                hi = t_val
            else:
                lo = t_val
            t_new = t_val - r / dr if dr > 0.0 else math.nan
            if not lo <= t_new <= hi or abs(t_new - t_val) > 0.5 * abs(dx_old):
                if lo > -inf and hi < inf:
                    t_new = 0.5 * (lo + hi)
                else:
                    # Open bracket (modifier): walk towards the root by at most one bound.
                    t_new = t_val - math.copysign(bound, r)
            dx_old = dx
            dx = t_new - t_val
            if abs(dx) <= tol:
                return t_new
            t_val = t_new
        raise RuntimeError(f"bit-torque solve did not converge at step {n}")

    def _call_modifier(
        mod: TorqueModifier, n: int, w: float, a: float, ang0: float, w0: float
    ) -> tuple[float, float]:
        t_sim = n * dt_s
        fac, ext = mod(
            {
                "t": t_sim - t_offset_s,
                "t_sim": t_sim,
                "angle": ang0 + 0.5 * dt_s * (w0 + w),
                "w": w,
                "a": a,
                "wob_N": wob_steps[n],
                "depth_m": depth_steps[n],
            }
        )
        return float(fac), float(ext)

    # Initial instant: the state is given, only the acceleration depends on T (kw = 0).
    w_prev = omega + float(c_w @ buf_a[:n2])
    af0 = float(c_a @ buf_a[:n2])
    t_prev = solve(w_prev, af0, 0.0, mobility, k0_steps[0], 0.0, 0, 0.0, w_prev)
    t_prev2 = t_prev
    angle = 0.0
    out_w[0] = w_prev
    out_a[0] = af0 - mobility * t_prev
    out_t[0] = t_prev

    n = 0
    fast = modifier is None
    for j in range(1, n_out):
        for _ in range(every):
            n += 1
            dot(q_mat, u_cur, out=y_nxt)
            wf = omega + y_nxt.item(n2)
            af = y_nxt.item(n2 + 1)
            k0 = k0_steps[n]
            guess = 2.0 * t_prev - t_prev2
            if fast:
                # Inlined copy of ``solve`` without the modifier: this loop is the hot path
                # (one function call per step would cost ~20 % of the run time).
                lo, hi = -bound, bound
                t_val = guess if -bound < guess < bound else t_prev
                dx = dx_old = 4.0 * bound
                for _it in range(max_iter):
                    w = wf - kw * t_val
                    a = af - ka * t_val
                    tw = tanh(b1 * w)
                    ta = tanh(be2 * a)
                    h = 1.0 + be1 * ta
                    if w > 0.0:
                        wb5 = w**b5
                        den = 1.0 + b3 * wb5
                        s = b2 * w**b4 / den
                        ds = s * (b4 - b3 * b5 * wb5 / den) / w
                    else:
                        s = ds = 0.0
                    r = t_val - k0 * (tw + s * h)
                    dr = 1.0 + k0 * (
                        kw * (b1 * (1.0 - tw * tw) + ds * h) + ka * s * be1 * be2 * (1.0 - ta * ta)
                    )
                    if r > 0.0:
                        hi = t_val
                    else:
                        lo = t_val
                    t_new = t_val - r / dr
                    # rtsafe rule: bisect when Newton leaves the bracket or stops halving the
                    # step (it can cycle on the tanh shoulders); this bounds the iterations.
                    if not lo <= t_new <= hi or abs(t_new - t_val) > 0.5 * abs(dx_old):
                        t_new = 0.5 * (lo + hi)
                    dx_old = dx
                    dx = t_new - t_val
                    if abs(dx) <= tol:
                        t_val = t_new
                        break
                    t_val = t_new
                else:
                    raise RuntimeError(f"bit-torque solve did not converge at step {n}")
            else:
                t_val = solve(wf, af, kw, ka, k0, guess, n, angle, w_prev)
            w = wf - kw * t_val
            angle += 0.5 * dt_s * (w_prev + w)
            w_prev = w
            t_prev2 = t_prev
            t_prev = t_val
            y_nxt[n2] = -t_val
            u_cur, u_nxt = u_nxt, u_cur
            y_cur, y_nxt = y_nxt, y_cur
        out_w[j] = w_prev
        out_a[j] = af - ka * t_prev
        out_t[j] = t_prev
        out_ang[j] = angle
    return _Trajectory(
        time_s=np.arange(n_out) * (every * dt_s),
        bit_speed=np.asarray(out_w),
        bit_accel=np.asarray(out_a),
        torque=np.asarray(out_t),
        angle=np.asarray(out_ang),
    )


def simulate_deterministic(
    omega_rad_s: float = 12.6,
    duration_s: float = 300.0,
    *,
    regime: str = "paper",
    law_overrides: Mapping[str, float] | None = None,
    n_modes: int = 10,
    dt_s: float = DEFAULT_MAX_DT_S,
    output_every: int = 1,
) -> pd.DataFrame:
    """Noise-free, eta-free response from rest (for the gamma and period checks).

    Parameters
    ----------
    omega_rad_s
        Top-drive speed, rad/s.
    duration_s
        Simulated time from the initial state, s.
    regime, law_overrides
        Law (see ``law_values``).
    n_modes
        Number of modes kept.
    dt_s
        Integration step, s.
    output_every
        Output every this many steps (1: every step, so extremes are exact).

    Returns
    -------
    pandas.DataFrame
        ``time_s``, ``bit_speed_rad_s``, ``bit_accel_rad_s2``, ``torque_on_bit_Nm``,
        ``bit_angle_rad``.
    """
    law = law_values(regime, law_overrides)
    n_steps = int(round(duration_s / dt_s))
    n_out = n_steps // output_every + 1
    k0 = [-law["b0"]] * (n_out * output_every + 1)
    traj = _integrate(omega_rad_s, string_modes(n_modes), law, dt_s, n_out, output_every, k0)
    return pd.DataFrame(
        {
            "time_s": traj.time_s,
            "bit_speed_rad_s": traj.bit_speed,
            "bit_accel_rad_s2": traj.bit_accel,
            "torque_on_bit_Nm": traj.torque,
            "bit_angle_rad": traj.angle,
        }
    )


# ---------------------------------------------------------------------------------------------
# Cycle analysis helpers (for the tests)
# ---------------------------------------------------------------------------------------------


def upward_crossings(time_s: np.ndarray, x: np.ndarray, level: float) -> np.ndarray:
    """Times (linearly interpolated) at which ``x`` crosses ``level`` upwards."""
    d = np.asarray(x, dtype=float) - level
    idx = np.flatnonzero((d[:-1] < 0.0) & (d[1:] >= 0.0))
    frac = d[idx] / (d[idx] - d[idx + 1])
    return time_s[idx] + frac * (time_s[idx + 1] - time_s[idx])


def stick_intervals(
    time_s: np.ndarray, bit_speed: np.ndarray, tol_rad_s: float = 1e-3
) -> list[tuple[float, float]]:
    """Maximal intervals in which ``|bit_speed| < tol_rad_s`` (start and end sample times)."""
    still = np.abs(np.asarray(bit_speed)) < tol_rad_s
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(float(time_s[s]), float(time_s[e])) for s, e in zip(starts, ends, strict=True)]


def cycle_statistics(
    time_s: np.ndarray, bit_speed: np.ndarray, omega_rad_s: float, tol_rad_s: float = 1e-3
) -> pd.DataFrame:
    """Per-cycle statistics; a cycle runs between two upward crossings of ``Omega / 2``.

    Returns
    -------
    pandas.DataFrame
        ``start_s``, ``period_s``, ``stick_s`` (longest interval with ``|w| < tol`` inside the
        cycle), ``w_max``, ``w_min``.
    """
    t = np.asarray(time_s, dtype=float)
    w = np.asarray(bit_speed, dtype=float)
    marks = upward_crossings(t, w, 0.5 * omega_rad_s)
    rows = []
    for t0, t1 in zip(marks[:-1], marks[1:], strict=True):
        sel = (t >= t0) & (t < t1)
        sticks = stick_intervals(t[sel], w[sel], tol_rad_s)
        longest = max((e - s for s, e in sticks), default=0.0)
        rows.append(
            {
                "start_s": t0,
                "period_s": t1 - t0,
                "stick_s": longest,
                "w_max": float(w[sel].max()),
                "w_min": float(w[sel].min()),
            }
        )
    return pd.DataFrame(rows, columns=["start_s", "period_s", "stick_s", "w_max", "w_min"])


# ---------------------------------------------------------------------------------------------
# Records
# ---------------------------------------------------------------------------------------------


@dataclass
class TwinSpec:
    """Full specification of one twin record.

    Attributes
    ----------
    regime
        ``"paper"`` (the printed law) or ``"full_stick"`` (``FULL_STICK_LAW``).
    omega_rad_s
        Top-drive speed, rad/s.
    duration_s
        Length of the returned record, s (after the warm-up).
    sample_rate_hz
        Sensor sample rate, Hz.
    smoothing
        ``"none"``, ``"moving_average"`` (centred, odd number of samples closest to
        ``smoothing_s``) or ``"lowpass"`` (zero-phase 4th-order Butterworth at ``lowpass_hz``).
        Applied to every channel but time, after the noise.
    smoothing_s, lowpass_hz
        Smoothing window, s, and low-pass corner, Hz.
    torque_noise_Nm, speed_noise_rad_s, top_speed_noise_rad_s, wob_noise_N, depth_noise_m
        Standard deviations of the independent white Gaussian noise added to each channel.
    eta_scale
        Multiplies the standard deviation of ``eta`` (0: deterministic law).
    seed
        Seed of every random stream (eta, WOB, noise; independent streams).
    n_modes
        Number of modes kept.
    dt_s
        Integration step; ``None`` picks the largest step <= 2.5 ms that divides the sample
        period. It must divide the sample period so samples fall on step instants.
    warmup_s
        Simulated time dropped before the record starts (start-up transient).
    torque_modifier
        Optional ``f(state) -> (factor, extra_Nm)`` evaluated inside every step, so
        ``tob = tob_law * factor + extra_Nm`` (it changes the dynamics). ``state`` is a mapping
        with ``t`` (record time, s, negative in the warm-up), ``t_sim`` (time from the start of
        the simulation), ``angle`` (bit angle, rad, 0 at the start of the simulation), ``w``
        (bit speed, rad/s), ``a`` (bit acceleration, rad/s^2), ``wob_N`` and ``depth_m`` (true
        values). ``w`` and ``a`` are the current iterate of the implicit solve: the modifier may
        depend on them (its derivative enters the Newton by a forward difference), but it must
        be a deterministic, continuous function of them.
    measurement_modifier
        Optional ``g(time_s, channels) -> channels`` applied to the true channels (the whole
        simulation at the sample rate, including the warm-up; ``time_s`` is record time,
        negative in the warm-up) before the noise. It may return a subset of the channels.
    law_overrides, psd_overrides
        Replace individual law parameters (``b0..b5, beta1, beta2``) or PSD parameters
        (``f0, A0, a, b``).
    wob_mean_N, wob_rel_std, wob_periods_s, wob_components
        True WOB: mean plus ``wob_components`` random-phase sinusoids with periods drawn
        uniformly in ``wob_periods_s``, total standard deviation ``wob_rel_std * mean``.
    depth_start_m, rop_m_per_h
        Depth at record time 0 and rate of penetration at the mean WOB (proportional to WOB).
    """

    regime: str = "paper"
    omega_rad_s: float = 12.6
    duration_s: float = 600.0
    sample_rate_hz: float = 50.0
    smoothing: str = "none"
    smoothing_s: float = 0.1
    lowpass_hz: float = 2.0
    torque_noise_Nm: float = 60.0
    speed_noise_rad_s: float = 0.03
    top_speed_noise_rad_s: float = 0.01
    wob_noise_N: float = 500.0
    depth_noise_m: float = 0.0
    eta_scale: float = 1.0
    seed: int = 0
    n_modes: int = 10
    dt_s: float | None = None
    warmup_s: float = 150.0
    torque_modifier: TorqueModifier | None = None
    measurement_modifier: MeasurementModifier | None = None
    law_overrides: dict[str, float] = field(default_factory=dict)
    psd_overrides: dict[str, float] = field(default_factory=dict)
    wob_mean_N: float = 100e3
    wob_rel_std: float = 0.08
    wob_periods_s: tuple[float, float] = (60.0, 300.0)
    wob_components: int = 6
    depth_start_m: float = 5200.0
    rop_m_per_h: float = 15.0

    def __post_init__(self) -> None:
        if self.regime not in REGIME_LAWS:
            raise ValueError(f"regime must be one of {sorted(REGIME_LAWS)}, got {self.regime!r}")
        if self.smoothing not in _SMOOTHINGS:
            raise ValueError(f"smoothing must be one of {_SMOOTHINGS}, got {self.smoothing!r}")
        if self.sample_rate_hz <= 0 or self.duration_s <= 0 or self.warmup_s < 0:
            raise ValueError("sample_rate_hz and duration_s must be > 0, warmup_s >= 0")
        unknown = set(self.psd_overrides) - set(_PSD_KEYS)
        if unknown:
            raise KeyError(f"unknown PSD parameters {sorted(unknown)}; expected {_PSD_KEYS}")
        law_values(self.regime, self.law_overrides)  # validates the keys
        _ = self.integration_step_s  # validates dt_s against the sample period

    @property
    def law(self) -> dict[str, float]:
        """Law parameters of the record."""
        return law_values(self.regime, self.law_overrides)

    @property
    def psd(self) -> dict[str, float]:
        """PSD parameters of ``eta``."""
        return {**PAPER_PSD, **{k: float(v) for k, v in self.psd_overrides.items()}}

    @property
    def integration_step_s(self) -> float:
        """The integration step actually used (see ``dt_s``)."""
        period = 1.0 / self.sample_rate_hz
        if self.dt_s is None:
            steps = math.ceil(period / DEFAULT_MAX_DT_S - 1e-9)
            return period / steps
        steps = period / self.dt_s
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ValueError(f"dt_s={self.dt_s} does not divide the sample period {period} s")
        return period / round(steps)


@dataclass
class TwinTruth:
    """What was used to make a record, and the noise-free signals at the sample rate.

    Attributes
    ----------
    law
        Law parameters by name (``b0..b5, beta1, beta2``).
    psd
        ``f0, A0, a, b`` and ``eta_scale``.
    noise
        Noise standard deviation per channel.
    smoothing
        ``kind``, ``smoothing_s``, ``window_samples`` (moving average) and ``lowpass_hz``.
    sample_rate_hz, duration_s, regime, omega_rad_s, n_modes, dt_s, warmup_s, seed
        As used.
    natural_frequencies_hz
        Natural frequencies of the kept modes.
    signals
        Noise-free truth over the record (same ``time_s`` as the frame): ``bit_speed_rad_s``,
        ``bit_accel_rad_s2``, ``torque_on_bit_Nm``, ``eta``, ``bit_angle_rad``, ``wob_N``,
        ``depth_m``. These are the physical signals, before any measurement modifier.
    """

    law: dict[str, float]
    psd: dict[str, float]
    noise: dict[str, float]
    smoothing: dict[str, Any]
    sample_rate_hz: float
    duration_s: float
    regime: str
    omega_rad_s: float
    n_modes: int
    dt_s: float
    warmup_s: float
    seed: int
    natural_frequencies_hz: np.ndarray
    signals: pd.DataFrame


def _wob_model(spec: TwinSpec, rng: np.random.Generator) -> Callable[[np.ndarray], tuple]:
    """True WOB and depth as functions of record time (depth from the exact WOB integral)."""
    k = max(int(spec.wob_components), 0)
    periods = rng.uniform(spec.wob_periods_s[0], spec.wob_periods_s[1], size=k)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=k)
    # Equal amplitudes: a sum of k sinusoids of amplitude A has variance k A^2 / 2.
    amp = spec.wob_rel_std * spec.wob_mean_N * math.sqrt(2.0 / k) if k else 0.0
    rop_m_s = spec.rop_m_per_h / 3600.0

    def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        arg = 2.0 * math.pi * t[..., None] / periods + phases
        wob = spec.wob_mean_N + amp * np.sin(arg).sum(axis=-1)
        # depth = depth0 + rop / wob_mean * integral_0^t wob: analytic, depth(0) = depth0.
        integral = spec.wob_mean_N * t + (
            amp * periods / (2.0 * math.pi) * (np.cos(phases) - np.cos(arg))
        ).sum(axis=-1)
        depth = spec.depth_start_m + rop_m_s / spec.wob_mean_N * integral
        return wob, depth

    return evaluate


def _smoothing_window(spec: TwinSpec) -> int:
    """Odd number of samples closest to ``smoothing_s`` (at least 1)."""
    x = spec.smoothing_s * spec.sample_rate_hz
    return max(1, 2 * int(math.floor(x / 2.0)) + 1)


def _smooth(x: np.ndarray, spec: TwinSpec) -> np.ndarray:
    if spec.smoothing == "moving_average":
        return scipy.ndimage.uniform_filter1d(x, _smoothing_window(spec), mode="nearest")
    if spec.smoothing == "lowpass":
        sos = scipy.signal.butter(4, spec.lowpass_hz, fs=spec.sample_rate_hz, output="sos")
        return scipy.signal.sosfiltfilt(sos, x)
    return x


def _margin_s(spec: TwinSpec) -> float:
    """Extra simulated time after the record so the smoothing has no end effect inside it."""
    if spec.smoothing == "lowpass":
        return max(5.0, 10.0 / spec.lowpass_hz)
    if spec.smoothing == "moving_average":
        return max(5.0, 2.0 * spec.smoothing_s)
    return 0.0


def _spec_key(spec: TwinSpec) -> str | None:
    """Cache key of a spec, or ``None`` when it holds callables (they cannot be keyed)."""
    if spec.torque_modifier is not None or spec.measurement_modifier is not None:
        return None
    fields = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    source = Path(__file__).read_bytes()
    text = json.dumps(fields, sort_keys=True, default=list)
    return hashlib.sha256(source + text.encode()).hexdigest()[:32]


def make_record(spec: TwinSpec | None = None) -> tuple[pd.DataFrame, TwinTruth]:
    """Simulate the string and return what the downhole sensor records, and the truth.

    Steps: simulate (warm-up + record + smoothing margin) with ``eta`` and the torque modifier
    inside the step; sample the true signals at the sample rate (exact step instants); apply
    the measurement modifier; add independent white noise per channel; smooth; drop the warm-up
    and the margin. With ``DRILLID_TWIN_CACHE`` set to a folder, records of specs without
    callables are cached there (atomic writes, safe with pytest-xdist); the key includes the
    generator source so editing it invalidates the cache.

    Parameters
    ----------
    spec
        Record specification (defaults of ``TwinSpec`` when omitted).

    Returns
    -------
    frame
        Columns ``CANONICAL_COLUMNS``; ``time_s`` starts at 0.
    truth
        ``TwinTruth``.
    """
    spec = TwinSpec() if spec is None else spec
    cache_dir = os.environ.get(_CACHE_ENV)
    key = _spec_key(spec) if cache_dir else None
    if key is not None:
        path = Path(cache_dir) / f"twin_{key}.pkl"
        if path.is_file():
            with path.open("rb") as fh:
                return pickle.load(fh)
    result = _make_record(spec)
    if key is not None:
        folder = Path(cache_dir)
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".twin_", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, folder / f"twin_{key}.pkl")  # atomic: readers see all or nothing
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return result


def _make_record(spec: TwinSpec) -> tuple[pd.DataFrame, TwinTruth]:
    law = spec.law
    psd = spec.psd
    fs = float(spec.sample_rate_hz)
    period = 1.0 / fs
    dt = spec.integration_step_s
    every = int(round(period / dt))
    n_warm = int(round(spec.warmup_s * fs))
    n_rec = int(round(spec.duration_s * fs))
    n_tail = int(math.ceil(_margin_s(spec) * fs))
    n_out = n_warm + n_rec + n_tail
    n_steps = (n_out - 1) * every
    warm_s = n_warm * period

    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(spec.seed).spawn(7)]
    rng_eta, rng_wob, *rng_noise = streams

    # eta on a grid twice finer than the sensor rate, then linear interpolation to the steps.
    eta_dt = 0.5 * period
    t_eta, eta_grid = synthesize_eta(n_steps * dt + eta_dt, eta_dt, rng_eta, psd, spec.eta_scale)
    t_steps = np.arange(n_steps + 1) * dt
    eta_steps = np.interp(t_steps, t_eta, eta_grid)
    if np.min(1.0 + eta_steps) <= 0.0:
        raise ValueError("eta_scale too large: 1 + eta(t) reaches zero and the law flips sign")
    k0_steps = (-law["b0"] * (1.0 + eta_steps)).tolist()

    wob_depth = _wob_model(spec, rng_wob)
    wob_steps = depth_steps = None
    if spec.torque_modifier is not None:
        wob_s, depth_s = wob_depth(t_steps - warm_s)
        wob_steps, depth_steps = wob_s.tolist(), depth_s.tolist()

    traj = _integrate(
        spec.omega_rad_s,
        string_modes(spec.n_modes),
        law,
        dt,
        n_out,
        every,
        k0_steps,
        modifier=spec.torque_modifier,
        t_offset_s=warm_s,
        wob_steps=wob_steps,
        depth_steps=depth_steps,
    )
    t_rec = traj.time_s - warm_s
    wob, depth = wob_depth(t_rec)
    true = {
        "bit_speed_rad_s": traj.bit_speed,
        "torque_on_bit_Nm": traj.torque,
        "top_speed_rad_s": np.full(n_out, float(spec.omega_rad_s)),
        "wob_N": wob,
        "depth_m": depth,
    }
    measured = dict(true)
    if spec.measurement_modifier is not None:
        changed = spec.measurement_modifier(t_rec.copy(), {k: v.copy() for k, v in true.items()})
        for name, values in changed.items():
            if name not in measured:
                raise KeyError(f"measurement_modifier returned unknown channel {name!r}")
            values = np.asarray(values, dtype=float)
            if values.shape != (n_out,):
                raise ValueError(f"measurement_modifier changed the length of {name!r}")
            measured[name] = values
    noise = {
        "bit_speed_rad_s": spec.speed_noise_rad_s,
        "torque_on_bit_Nm": spec.torque_noise_Nm,
        "top_speed_rad_s": spec.top_speed_noise_rad_s,
        "wob_N": spec.wob_noise_N,
        "depth_m": spec.depth_noise_m,
    }
    keep = slice(n_warm, n_warm + n_rec)
    frame = {"time_s": np.arange(n_rec) * period}
    for (name, std), rng in zip(noise.items(), rng_noise, strict=True):
        # Each channel draws from its own stream so changing one noise level leaves the others.
        signal = measured[name] + std * rng.standard_normal(n_out)
        frame[name] = _smooth(signal, spec)[keep]
    eta_samples = np.interp(traj.time_s, t_eta, eta_grid)
    signals = pd.DataFrame(
        {
            "time_s": frame["time_s"],
            "bit_speed_rad_s": traj.bit_speed[keep],
            "bit_accel_rad_s2": traj.bit_accel[keep],
            "torque_on_bit_Nm": traj.torque[keep],
            "eta": eta_samples[keep],
            "bit_angle_rad": traj.angle[keep],
            "wob_N": wob[keep],
            "depth_m": depth[keep],
        }
    )
    truth = TwinTruth(
        law=law,
        psd={**psd, "eta_scale": float(spec.eta_scale)},
        noise=noise,
        smoothing={
            "kind": spec.smoothing,
            "smoothing_s": spec.smoothing_s,
            "window_samples": _smoothing_window(spec) if spec.smoothing == "moving_average" else 1,
            "lowpass_hz": spec.lowpass_hz,
        },
        sample_rate_hz=fs,
        duration_s=n_rec * period,
        regime=spec.regime,
        omega_rad_s=float(spec.omega_rad_s),
        n_modes=spec.n_modes,
        dt_s=dt,
        warmup_s=warm_s,
        seed=spec.seed,
        natural_frequencies_hz=natural_frequencies(spec.n_modes),
        signals=signals,
    )
    return pd.DataFrame(frame, columns=list(CANONICAL_COLUMNS)), truth


def write_record(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write a record as CSV with the canonical column names (in canonical order).

    Parameters
    ----------
    frame
        A frame returned by ``make_record``.
    path
        Output file.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    missing = [c for c in CANONICAL_COLUMNS if c not in frame.columns]
    if missing:
        raise KeyError(f"frame lacks canonical columns {missing}")
    out = Path(path)
    frame.loc[:, list(CANONICAL_COLUMNS)].to_csv(out, index=False, float_format="%.10g")
    return out
