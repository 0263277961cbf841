"""A line-by-line Python transcription of ``drillid/simulate/driver.c``, for tests only.

The library has one integrator loop, the compiled driver. This transcription runs the same
CasADi kernels through CasADi's virtual machine, step by step, so a test can check that the C
loop does what its algorithm says (the safeguarded Newton iteration, the blow-up and
non-finite checks, the output interpolation) on a normal run and on failures. It is some 900
times slower than the driver: keep the runs short. Change it together with driver.c.
"""

from __future__ import annotations

import math

import numpy as np

from drillid.simulate.result import OUTPUT_COLUMNS
from drillid.simulate.runner import (
    N_STATS,
    STATUS_BLOWUP,
    STATUS_NO_CONVERGENCE,
    STATUS_NONFINITE_LAW,
    STATUS_OK,
    LoopOutput,
    StepPlan,
)
from drillid.simulate.schemes import Kernels, Scheme


def interpolate(t: float, inputs: np.ndarray, input_dt: float) -> np.ndarray:
    """``interpolate`` of driver.c: [t, inputs at t], linear, clamped at both ends."""
    n_rows = inputs.shape[0]
    position = t / input_dt
    if n_rows <= 1 or position <= 0.0:
        row = inputs[0]
    elif position >= n_rows - 1:
        row = inputs[-1]
    else:
        i = int(position)
        fraction = position - i
        row = inputs[i] + fraction * (inputs[i + 1] - inputs[i])
    return np.concatenate([[t], row])


def solve_torque(kernels: Kernels, torque: float, w_star: float, a_star: float, z: np.ndarray,
                 params: np.ndarray, constants: np.ndarray, rtol: float, max_iter: int
                 ) -> tuple[float, float, float, float, float, int, int]:
    """``solve_torque`` of driver.c: (torque, residual, w, a, tob, evaluations, converged).

    ``converged`` is 0, 1, or 2 when the root was bracketed at a jump of R (stick).
    """
    t, r, slope = torque, 0.0, 0.0
    w = a = tob = 0.0
    lo, hi = -math.inf, math.inf
    evaluations, converged = 0, False
    step = step_before = math.inf
    while evaluations < max_iter:
        r, slope, w, a, tob, curvature, third, reach = (float(v) for v in kernels.residual(
            t, w_star, a_star, z, params, constants))
        evaluations += 1
        if math.isfinite(r) and abs(r) <= rtol * (1.0 + abs(t)):
            converged = True
            break
        if math.isfinite(r):
            if r > 0.0:
                hi = t
            else:
                lo = t
        if hi - lo <= rtol * (1.0 + abs(t)):
            new = 0.5 * (lo + hi)
            w += constants[0] * (new - t)
            a += constants[1] * (new - t)
            t, tob, r, converged = new, -new, 0.0, 2  # at a jump of R: stick
            break
        ok = math.isfinite(r) and math.isfinite(slope) and slope > 0.0
        new = t - r / slope if ok else math.nan
        if abs(new - t) <= rtol * (1.0 + abs(t)):
            w += constants[0] * (new - t)
            a += constants[1] * (new - t)
            tob += (slope - 1.0) * (new - t)
            t, r, converged = new, 0.0, 1
            break
        if math.isfinite(new) and math.isfinite(curvature):
            discriminant = slope * slope - 2.0 * curvature * r
            if discriminant > 0.0:  # the root of the quadratic Taylor model nearest t
                new = t - 2.0 * r / (slope + math.sqrt(discriminant))
        step_before = step
        newton = True
        if not (lo < new < hi) or (math.isfinite(lo) and math.isfinite(hi)
                                   and abs(new - t) > 0.5 * abs(step_before)):
            newton = False
            if math.isfinite(lo) and math.isfinite(hi):
                stick = t - w / constants[0] if constants[0] != 0.0 else math.nan
                probe = 0.25 * rtol * (1.0 + abs(stick))
                near = min(abs(lo - stick), abs(hi - stick))
                far = max(abs(lo - stick), abs(hi - stick))
                if stick - probe > lo and stick + probe < hi:
                    new = stick - probe
                elif stick > lo and stick + probe < hi:
                    new = stick + probe
                elif not (lo < stick < hi) and near > 0.0 and far > 4.0 * near:
                    new = stick + math.copysign(math.sqrt(near * far), lo - stick)
                else:
                    new = 0.5 * (lo + hi)
            elif math.isfinite(r):
                new = t - r
            else:
                break
        step = new - t
        if new == t:
            converged = True
            break
        if newton and math.isfinite(third) and abs(step) <= reach:
            # Accepted unevaluated: the cubic term far below the tolerance, within the reach.
            if abs(third) * abs(step) ** 3 <= 0.06 * rtol * (1.0 + abs(new)):
                w += constants[0] * step
                a += constants[1] * step
                tob += (slope - 1.0) * step + 0.5 * curvature * step * step
                r, t, converged = 0.0, new, True
                break
        t = new
    return t, r, w, a, tob, evaluations, converged


def integrate(kernels: Kernels, plan: StepPlan) -> LoopOutput:
    """``drillid_run`` of driver.c (start time 0, initial torque 0)."""
    c = plan.constants
    raw = np.zeros(N_STATS)
    raw[4] = -1.0
    out = np.zeros((plan.output_rows, len(OUTPUT_COLUMNS)))
    x = np.array(plan.state, dtype=float)
    z_prev = interpolate(0.0, plan.inputs, plan.input_dt)
    theta = 0.0  # the bit's angle, when the law uses it (plan.angle_slot >= 0)
    if plan.angle_slot >= 0:
        z_prev[plan.angle_slot] = theta
    w_star, a_star = (float(v) for v in kernels.start(x, z_prev, c))
    c_start = c.copy()
    c_start[Scheme.C_W], c_start[Scheme.C_A] = 0.0, c[Scheme.C_A0]
    torque, residual, w, a, tob, _, _ = solve_torque(
        kernels, 0.0, w_star, a_star, z_prev, plan.params, c_start, plan.rtol, plan.max_iter)
    if not math.isfinite(residual):
        raw[4] = 0.0
        return LoopOutput(out, raw, STATUS_NONFINITE_LAW)
    torque_before = torque_before2 = torque  # no history yet: start from the torque itself
    observed = (np.asarray(kernels.observe(x, torque, z_prev, c)).ravel() if plan.record_top
                else np.full(3, math.nan))
    previous = np.array([0.0, w, a, tob, z_prev[1], *observed])
    j = 0
    while j < plan.output_rows and plan.output_t0 + j * plan.output_dt <= 1e-9 * plan.dt:
        out[j] = previous
        out[j, 0] = plan.output_t0 + j * plan.output_dt
        j += 1
    status = STATUS_OK
    tob_before = tob
    for n in range(1, plan.steps + 1):
        t = n * plan.dt
        z_next = interpolate(t, plan.inputs, plan.input_dt)
        if plan.angle_slot >= 0:
            z_next[plan.angle_slot] = theta + plan.dt * w + 0.5 * plan.dt**2 * a
        w_before, a_before = w, a
        xhat, w_star, a_star = kernels.predict(x, torque, z_prev, z_next, c)
        guess = 3.0 * torque - 3.0 * torque_before + torque_before2  # the predictor
        torque_before2, torque_before = torque_before, torque
        torque, residual, w, a, tob, evaluations, converged = solve_torque(
            kernels, guess, float(w_star), float(a_star), z_next, plan.params, c, plan.rtol,
            plan.max_iter)
        raw[0] += evaluations
        raw[1] = max(raw[1], evaluations)
        if not math.isfinite(residual):
            status, raw[4] = STATUS_NONFINITE_LAW, n
            break
        if not converged:
            raw[3] += 1
            raw[2] = max(raw[2], abs(residual))
        x = np.asarray(kernels.update(xhat, torque, z_next, c)).ravel()
        if not math.isfinite(w) or abs(w) > plan.speed_limit or not math.isfinite(torque):
            status, raw[4] = STATUS_BLOWUP, n
            break
        theta += 0.5 * plan.dt * (w_before + w) + plan.dt**2 * (a_before - a) / 12.0
        recorded = 0.5 * (tob + tob_before) if converged == 2 else tob
        tob_before = tob
        if plan.record_top:
            observed = np.asarray(kernels.observe(x, torque, z_next, c)).ravel()
        row = np.array([t, w, a, recorded, z_next[1], *observed])
        while j < plan.output_rows and plan.output_t0 + j * plan.output_dt <= t + 1e-9 * plan.dt:
            tj = plan.output_t0 + j * plan.output_dt
            fraction = (tj - previous[0]) / plan.dt
            out[j] = previous + fraction * (row - previous)
            out[j, 0] = tj
            j += 1
        previous = row
        z_prev = z_next
    raw[5] = torque
    if status == STATUS_OK and raw[3] > 0:
        status = STATUS_NO_CONVERGENCE
    return LoopOutput(out, raw, status)
