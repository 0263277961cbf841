/* drillid fixed-step driver.
 *
 * The physics is not here: it lives in the CasADi-generated kernels included below
 * (drillid_start, drillid_predict, drillid_residual, drillid_update, drillid_observe),
 * generated from the symbolic law and scheme. This file only loops over time steps,
 * interpolates the inputs, solves the scalar implicit torque equation of every step to tolerance
 * with a safeguarded Newton iteration, and records the output grid (the bit's response and what
 * drillid_observe reports at the top: its speed, the string's torque there, the motor's).
 *
 * The residual R(T) is monotone increasing in T, so a bracket [lo, hi] is kept from the sign of
 * R at every iterate; a Newton step that leaves the bracket (or has a non-positive slope) is
 * replaced by bisection. This converges for any start. The start is the quadratic
 * extrapolation of the last three steps' torques (a predictor): the torque changes smoothly over
 * most steps. Each step of the iteration is the root of R's quadratic Taylor model (the
 * kernel returns R'' and R'''), and it is accepted without evaluating there when the cubic
 * term is far inside the tolerance and the step stays within the reach the kernel states (see
 * solve_torque). At a 20-ms step on the paper's case this needs 1.23 residual evaluations per
 * step deterministic, 1.55-1.9 with eta (6-27 rad/s), against 2.2 and 2.2-2.65 with Newton
 * steps accepted on a curvature measured between two iterates, 2.4-2.7 with no acceptance,
 * 2.6-3.0 from a linear extrapolation and 3.2-4.5 from the previous torque.
 *
 * A law whose torque jumps off zero speed (w^b4 with a small b4, as the reconstructed set
 * calibration/paper_reconstructed.toml) makes R jump where the bit sticks: no T meets |R| <= tol
 * there, and the root is accepted once bracketed to the tolerance in T, found by probing just
 * either side of the torque of zero speed (see solve_torque). On that law: 3.1 evaluations per
 * step at 5 ms, 17 at most (55-64 by bisection alone).
 *
 * A non-finite residual (the law evaluated to inf or NaN where no bracket is left to bisect)
 * stops the run at that step with DRILLID_NONFINITE_LAW: it is a property of the law and its
 * parameters, not a convergence failure, and no later step could be trusted.
 *
 * tests/simulate/reference_loop.py transcribes this file line by line in Python; a test runs
 * both and compares trajectories, statistics and failures. Change them together.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "drillid_kernels.c"

#define DRILLID_MAX_ARGS 16

/* Status codes returned to Python. */
#define DRILLID_OK 0
#define DRILLID_BLOWUP 1
#define DRILLID_NO_CONVERGENCE 2
#define DRILLID_BAD_ALLOC 3
#define DRILLID_KERNEL_ERROR 4
#define DRILLID_NONFINITE_LAW 5

/* Output columns. */
#define OUT_TIME 0
#define OUT_SPEED 1
#define OUT_ACCELERATION 2
#define OUT_TORQUE 3
#define OUT_ETA 4
#define OUT_OMEGA 5
#define OUT_TOP_TORQUE 6
#define OUT_MOTOR_TORQUE 7
#define OUT_COLUMNS 8

typedef struct {
    casadi_int *iw;
    casadi_real *w;
} workspace;

static int workspace_init(workspace *work) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w, max_iw = 1, max_w = 1;
    drillid_predict_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > DRILLID_MAX_ARGS || sz_res > DRILLID_MAX_ARGS) return DRILLID_BAD_ALLOC;
    if (sz_iw > max_iw) max_iw = sz_iw;
    if (sz_w > max_w) max_w = sz_w;
    drillid_residual_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > DRILLID_MAX_ARGS || sz_res > DRILLID_MAX_ARGS) return DRILLID_BAD_ALLOC;
    if (sz_iw > max_iw) max_iw = sz_iw;
    if (sz_w > max_w) max_w = sz_w;
    drillid_update_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > DRILLID_MAX_ARGS || sz_res > DRILLID_MAX_ARGS) return DRILLID_BAD_ALLOC;
    if (sz_iw > max_iw) max_iw = sz_iw;
    if (sz_w > max_w) max_w = sz_w;
    drillid_start_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > DRILLID_MAX_ARGS || sz_res > DRILLID_MAX_ARGS) return DRILLID_BAD_ALLOC;
    if (sz_iw > max_iw) max_iw = sz_iw;
    if (sz_w > max_w) max_w = sz_w;
    drillid_observe_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > DRILLID_MAX_ARGS || sz_res > DRILLID_MAX_ARGS) return DRILLID_BAD_ALLOC;
    if (sz_iw > max_iw) max_iw = sz_iw;
    if (sz_w > max_w) max_w = sz_w;
    work->iw = (casadi_int *)malloc(sizeof(casadi_int) * max_iw);
    work->w = (casadi_real *)malloc(sizeof(casadi_real) * max_w);
    if (!work->iw || !work->w) return DRILLID_BAD_ALLOC;
    return DRILLID_OK;
}

static void workspace_free(workspace *work) {
    free(work->iw);
    free(work->w);
}

/* What the top reports at state x with applied bit torque `torque` (drillid_observe): its
 * speed, the string's torque at the top and the motor's torque, into observed[0..2]. */
static int observe(const double *x, double torque, const double *z, const double *consts,
                   workspace *work, double *observed) {
    const casadi_real *arg[DRILLID_MAX_ARGS];
    casadi_real *res[DRILLID_MAX_ARGS];
    arg[0] = x;
    arg[1] = &torque;
    arg[2] = z;
    arg[3] = consts;
    res[0] = observed;
    return drillid_observe(arg, res, work->iw, work->w, 0);
}

/* Linear interpolation of the input rows at time t (clamped at both ends). Column 0 of z is
 * the time itself; the n_cols input columns follow. */
static void interpolate(double t, long n_rows, double t0, double dt_in, int n_cols,
                        const double *inputs, double *z) {
    double position = (t - t0) / dt_in;
    long i;
    double fraction;
    int k;
    z[0] = t;
    if (n_rows <= 1 || position <= 0.0) {
        for (k = 0; k < n_cols; ++k) z[1 + k] = inputs[k];
        return;
    }
    if (position >= (double)(n_rows - 1)) {
        for (k = 0; k < n_cols; ++k) z[1 + k] = inputs[(n_rows - 1) * n_cols + k];
        return;
    }
    i = (long)position;
    fraction = position - (double)i;
    for (k = 0; k < n_cols; ++k) {
        double a = inputs[i * n_cols + k], b = inputs[(i + 1) * n_cols + k];
        z[1 + k] = a + fraction * (b - a);
    }
}

/* Solve R(T) = 0 for the applied bit torque. Returns the number of residual evaluations (-1 if
 * a kernel failed); *converged tells whether the root was found: |R| <= tol, or the step to it
 * below the tolerance in T or predicted far inside it (1), or the root bracketed to the
 * tolerance at a jump of R, where the bit sticks and the law has no value (2). *torque and
 * *residual_out receive the last iterate and its residual (non-finite if the law gave up
 * there), w, a, tob the kinematics and torque on bit at it. */
static int solve_torque(double *torque, double w_star, double a_star, const double *z,
                        const double *params, const double *consts, double rtol, int max_iter,
                        workspace *work, double *residual_out, double *w, double *a,
                        double *tob, int *converged) {
    const casadi_real *arg[DRILLID_MAX_ARGS];
    casadi_real *res[DRILLID_MAX_ARGS];
    double t = *torque, r = 0.0, slope = 0.0, curvature = 0.0, third = 0.0, reach = 0.0;
    double lo = -INFINITY, hi = INFINITY, next, tol;
    int evaluations = 0, newton;
    arg[0] = &t;
    arg[1] = &w_star;
    arg[2] = &a_star;
    arg[3] = z;
    arg[4] = params;
    arg[5] = consts;
    res[0] = &r;
    res[1] = &slope;
    res[2] = w;
    res[3] = a;
    res[4] = tob;
    res[5] = &curvature;
    res[6] = &third;
    res[7] = &reach;
    *converged = 0;
    /* Safeguarded Newton (as rtsafe), each step the root of R's quadratic Taylor model (Newton
     * corrected by the curvature: third-order convergence). Inside a two-sided bracket, bisect
     * whenever the step leaves it or does not at least halve the step before last, so kinks
     * (w = 0) cannot make it cycle. While the root is bracketed on one side only, every iterate
     * lies on the same side of it and cycling is impossible: the step is kept however long (it
     * either converges monotonically or overshoots, which closes the bracket). Replacing it by
     * a unit-slope step there crawled where dR/dT is far below one (a law falling steeply
     * with speed: dR/dT = 0.12 at 20 ms for calibration/paper_reconstructed.toml, 80
     * evaluations without converging). */
    double step = INFINITY, step_before = INFINITY;
    while (evaluations < max_iter) {
        if (drillid_residual(arg, res, work->iw, work->w, 0)) return -1;
        ++evaluations;
        tol = rtol * (1.0 + fabs(t)); /* N m: of R, of the bracket and of a Newton step */
        if (isfinite(r) && fabs(r) <= tol) {
            *converged = 1;
            break;
        }
        if (isfinite(r)) {
            if (r > 0.0) hi = t; else lo = t;
        }
        if (hi - lo <= tol) {
            /* The root is bracketed to the tolerance, in N m of torque, although |R| is not
             * below it: R jumps there. It does where the law's torque jumps at zero speed
             * (w^b4 with a small b4 is a step): the bit sticks, the torque is the one the
             * string transmits, and the law's value at either end is not it. The middle of
             * the bracket is the root; the kinematics are linear in T. */
            next = 0.5 * (lo + hi);
            *w += consts[0] * (next - t);
            *a += consts[1] * (next - t);
            t = next;
            *tob = -t;
            r = 0.0;
            *converged = 2; /* at a jump of R: the bit sticks */
            break;
        }
        next = (isfinite(r) && isfinite(slope) && slope > 0.0) ? t - r / slope : NAN;
        if (fabs(next - t) <= tol) {
            /* The Newton correction is below the tolerance in N m of torque although |R| is
             * not: R is so steep here (a law rising almost vertically off zero speed) that
             * one unit in the last place of T moves it by more than the tolerance. Accept
             * the corrected torque, moving the kinematics to it to first order. */
            *w += consts[0] * (next - t);
            *a += consts[1] * (next - t);
            *tob += (slope - 1.0) * (next - t);
            t = next;
            r = 0.0;
            *converged = 1;
            break;
        }
        if (isfinite(next) && isfinite(curvature)) {
            /* The root of r + slope s + curvature s^2 / 2 nearest s = 0 (the quadratic
             * formula in its stable form); without a real root, the Newton step. */
            double discriminant = slope * slope - 2.0 * curvature * r;
            if (discriminant > 0.0) next = t - 2.0 * r / (slope + sqrt(discriminant));
        }
        step_before = step;
        newton = 1;
        if (!(next > lo && next < hi)
            || (isfinite(lo) && isfinite(hi) && fabs(next - t) > 0.5 * fabs(step_before))) {
            newton = 0;
            if (isfinite(lo) && isfinite(hi)) {
                /* Where the bracket holds the torque of zero speed, probe just below and just
                 * above it before bisecting: if R jumps there (stick), two evaluations close
                 * the bracket, where bisection takes some fifty. */
                double stick = consts[0] != 0.0 ? t - *w / consts[0] : NAN;
                double probe = 0.25 * rtol * (1.0 + fabs(stick));
                double near = fmin(fabs(lo - stick), fabs(hi - stick));
                double far = fmax(fabs(lo - stick), fabs(hi - stick));
                if (stick - probe > lo && stick + probe < hi) {
                    next = stick - probe;
                } else if (stick > lo && stick + probe < hi) {
                    next = stick + probe;
                } else if (!(stick > lo && stick < hi) && near > 0.0 && far > 4.0 * near) {
                    /* A bracket on one side of zero speed, much closer to it at one end: the
                     * law changes on the scale of the distance from zero speed (w^b4), so
                     * bisect that distance geometrically (some five evaluations where
                     * halving it takes fifteen). */
                    next = stick + copysign(sqrt(near * far), lo - stick);
                } else {
                    next = 0.5 * (lo + hi);
                }
            } else if (isfinite(r)) {
                /* No usable Newton step (a non-positive or non-finite slope, or one that
                 * leaves the bracket) and an unbounded side: a unit-slope step, the slope of R
                 * without the law. */
                next = t - r;
            } else {
                break; /* non-finite residual and no finite bracket: nothing left to try */
            }
        }
        step = next - t;
        if (next == t) { /* bracket exhausted to machine precision */
            *converged = 1;
            break;
        }
        if (newton && isfinite(third) && fabs(step) <= reach) {
            /* Accept the step without evaluating at its end when the residual there, the
             * cubic term |d3R| |step|^3 / 6 the quadratic model leaves, is a hundred times
             * below the tolerance, and the step stays within the model's reach (the kernel's
             * last output): half the distance to zero speed, the law's kink (the branch w > 0
             * and the speed floor of drillid.model.law), and half the width of every switch
             * of the law (tanh(b1 w), the hysteresis' tanh(beta2 a)). Beyond it the derivatives
             * of a saturated switch are exponentially small, and the step may have flipped it:
             * without this bound, steps crossing the hysteresis switch missed the tolerance by
             * up to 5e10 times (tests/simulate/test_driver.py with the reach removed). w and a
             * are linear in T; tob = R - T to the same second order. */
            if (fabs(third) * fabs(step * step * step) <= 0.06 * rtol * (1.0 + fabs(next))) {
                *w += consts[0] * step;
                *a += consts[1] * step;
                *tob += (slope - 1.0) * step + 0.5 * curvature * step * step;
                r = 0.0;
                t = next;
                *converged = 1;
                break;
            }
        }
        t = next;
    }
    *torque = t;
    *residual_out = r;
    return evaluations;
}

/* Run n_steps steps of size dt from state x (updated in place to the final state), torque at
 * the start `torque0`, and write the output grid: n_out rows of OUT_COLUMNS, at times
 * out_t0 + j * out_dt, interpolated linearly between steps.
 *
 * stats[0] total residual evaluations, stats[1] largest count in one step, stats[2] largest
 * |R| of a step that did not converge, stats[3] steps that did not converge, stats[4] index of
 * the step that blew up or met a non-finite residual (or -1; 0 is the initial state),
 * stats[5] last applied torque.
 *
 * record_top = 0 skips drillid_observe and leaves the top's three columns NaN: a Monte Carlo
 * realization keeps only the bit's response, and the observation is 5-10 % of a step.
 *
 * angle_slot >= 0 is the position in z of the bit's angle (a law channel the run makes from
 * its own state, drillid.channels.STATE_CHANNELS): the angle starts at 0 at t0 and is the
 * integral of the bit speed. Each step's law sees the angle extrapolated from the step before,
 * theta + dt w + dt^2 a / 2 (error O(dt^3) against the end of the step), and once the step is
 * solved the angle advances by the Hermite rule dt (w0 + w1) / 2 + dt^2 (a0 - a1) / 12, exact
 * for a speed cubic in time. */
int drillid_run(long n_steps, double dt, double t0, double *x, double torque0, long n_rows,
                double in_t0, double in_dt, int n_cols, const double *inputs,
                const double *params, const double *consts, double rtol, int max_iter,
                double speed_limit, long n_out, double out_t0, double out_dt, double *out,
                double *stats, int record_top, int angle_slot) {
    workspace work;
    const casadi_real *arg[DRILLID_MAX_ARGS];
    casadi_real *res[DRILLID_MAX_ARGS];
    double z_prev[DRILLID_MAX_ARGS * 8], z_next[DRILLID_MAX_ARGS * 8];
    double *xhat, *xnext;
    double torque = torque0, torque_before, torque_before2, w_star = 0.0, a_star = 0.0, residual = 0.0;
    double w = 0.0, a = 0.0, tob = 0.0, tob_before;
    double theta = 0.0, w_before = 0.0, a_before = 0.0;
    double prev_row[OUT_COLUMNS], row[OUT_COLUMNS], observed[3] = {NAN, NAN, NAN};
    long n, j = 0, nx;
    int status = DRILLID_OK, converged, evaluations, k;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;

    for (k = 0; k < 6; ++k) stats[k] = 0.0;
    stats[4] = -1.0;
    if (n_cols + 1 > DRILLID_MAX_ARGS * 8) return DRILLID_BAD_ALLOC;
    if (angle_slot > n_cols) return DRILLID_BAD_ALLOC; /* z holds the time and n_cols inputs */
    if (workspace_init(&work)) return DRILLID_BAD_ALLOC;
    drillid_update_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    nx = (long)drillid_update_sparsity_out(0)[0];
    xhat = (double *)malloc(sizeof(double) * nx);
    xnext = (double *)malloc(sizeof(double) * nx);
    if (!xhat || !xnext) {
        workspace_free(&work);
        return DRILLID_BAD_ALLOC;
    }

    /* Kinematics and torque at the initial state (instantaneous problem: c_w = 0). */
    interpolate(t0, n_rows, in_t0, in_dt, n_cols, inputs, z_prev);
    if (angle_slot >= 0) z_prev[angle_slot] = theta;
    arg[0] = x;
    arg[1] = z_prev;
    arg[2] = consts;
    res[0] = &w_star;
    res[1] = &a_star;
    if (drillid_start(arg, res, work.iw, work.w, 0)) { status = DRILLID_KERNEL_ERROR; goto done; }
    {
        /* The start problem uses c_w = 0, c_a = c_a0 (constants 0 and 1 replaced). */
        double *consts0 = (double *)malloc(sizeof(double) * (size_t)drillid_residual_sparsity_in(5)[0]);
        long nc = (long)drillid_residual_sparsity_in(5)[0];
        if (!consts0) { status = DRILLID_BAD_ALLOC; goto done; }
        memcpy(consts0, consts, sizeof(double) * nc);
        consts0[0] = 0.0;
        consts0[1] = consts[2];
        evaluations = solve_torque(&torque, w_star, a_star, z_prev, params, consts0, rtol,
                                   max_iter, &work, &residual, &w, &a, &tob, &converged);
        free(consts0);
        if (evaluations < 0) { status = DRILLID_KERNEL_ERROR; goto done; }
        if (!isfinite(residual)) {
            status = DRILLID_NONFINITE_LAW;
            stats[4] = 0.0;
            goto done;
        }
    }
    tob_before = tob;
    torque_before = torque; /* no history yet: the first step starts from the torque itself */
    torque_before2 = torque;
    prev_row[OUT_TIME] = t0;
    prev_row[OUT_SPEED] = w;
    prev_row[OUT_ACCELERATION] = a;
    prev_row[OUT_TORQUE] = tob;
    prev_row[OUT_ETA] = z_prev[1];
    if (record_top && observe(x, torque, z_prev, consts, &work, observed)) {
        status = DRILLID_KERNEL_ERROR;
        goto done;
    }
    prev_row[OUT_OMEGA] = observed[0];
    prev_row[OUT_TOP_TORQUE] = observed[1];
    prev_row[OUT_MOTOR_TORQUE] = observed[2];
    /* Output rows at or before t0. */
    while (j < n_out && out_t0 + j * out_dt <= t0 + 1e-9 * dt) {
        memcpy(out + j * OUT_COLUMNS, prev_row, sizeof(prev_row));
        out[j * OUT_COLUMNS + OUT_TIME] = out_t0 + j * out_dt;
        ++j;
    }

    for (n = 1; n <= n_steps; ++n) {
        double t = t0 + n * dt;
        interpolate(t, n_rows, in_t0, in_dt, n_cols, inputs, z_next);
        if (angle_slot >= 0) z_next[angle_slot] = theta + dt * w + 0.5 * dt * dt * a;
        w_before = w;
        a_before = a;
        arg[0] = x;
        arg[1] = &torque;
        arg[2] = z_prev;
        arg[3] = z_next;
        arg[4] = consts;
        res[0] = xhat;
        res[1] = &w_star;
        res[2] = &a_star;
        if (drillid_predict(arg, res, work.iw, work.w, 0)) { status = DRILLID_KERNEL_ERROR; break; }
        {
            /* Predictor: start the iteration from the extrapolated torque. */
            double guess = 3.0 * torque - 3.0 * torque_before + torque_before2;
            torque_before2 = torque_before;
            torque_before = torque;
            torque = guess;
        }
        evaluations = solve_torque(&torque, w_star, a_star, z_next, params, consts, rtol,
                                   max_iter, &work, &residual, &w, &a, &tob, &converged);
        if (evaluations < 0) { status = DRILLID_KERNEL_ERROR; break; }
        stats[0] += evaluations;
        if (evaluations > stats[1]) stats[1] = evaluations;
        if (!isfinite(residual)) {
            status = DRILLID_NONFINITE_LAW;
            stats[4] = (double)n;
            break;
        }
        if (!converged) {
            stats[3] += 1.0;
            if (fabs(residual) > stats[2]) stats[2] = fabs(residual);
        }
        arg[0] = xhat;
        arg[1] = &torque;
        arg[2] = z_next;
        arg[3] = consts;
        res[0] = xnext;
        if (drillid_update(arg, res, work.iw, work.w, 0)) { status = DRILLID_KERNEL_ERROR; break; }
        memcpy(x, xnext, sizeof(double) * nx);
        if (!isfinite(w) || fabs(w) > speed_limit || !isfinite(torque)) {
            status = DRILLID_BLOWUP;
            stats[4] = (double)n;
            break;
        }
        theta += 0.5 * dt * (w_before + w) + dt * dt * (a_before - a) / 12.0;
        row[OUT_TIME] = t;
        row[OUT_SPEED] = w;
        row[OUT_ACCELERATION] = a;
        /* While the bit sticks at a jump of the law, zero speed at every step is a constraint,
         * and under the first-order hold of the torque its nodal values carry an undamped
         * alternation about the reaction torque (+-470 N m on the reconstructed law at 5 ms,
         * set by the mismatch at stick entry). It does not move the string, whose forcing
         * over a step is the mean of its two nodal torques; that mean is what is recorded
         * there (the law has no value at the jump). Elsewhere the record is the law's value
         * at the node, so a root just off zero speed on a near-vertical law still shows the
         * alternation for that step. */
        row[OUT_TORQUE] = converged == 2 ? 0.5 * (tob + tob_before) : tob;
        tob_before = tob;
        row[OUT_ETA] = z_next[1];
        if (record_top && observe(x, torque, z_next, consts, &work, observed)) {
            status = DRILLID_KERNEL_ERROR;
            break;
        }
        row[OUT_OMEGA] = observed[0];
        row[OUT_TOP_TORQUE] = observed[1];
        row[OUT_MOTOR_TORQUE] = observed[2];
        while (j < n_out && out_t0 + j * out_dt <= t + 1e-9 * dt) {
            double tj = out_t0 + j * out_dt;
            double fraction = (tj - prev_row[OUT_TIME]) / dt;
            for (k = 1; k < OUT_COLUMNS; ++k)
                out[j * OUT_COLUMNS + k] = prev_row[k] + fraction * (row[k] - prev_row[k]);
            out[j * OUT_COLUMNS + OUT_TIME] = tj;
            ++j;
        }
        memcpy(prev_row, row, sizeof(row));
        memcpy(z_prev, z_next, sizeof(double) * (size_t)(n_cols + 1));
    }
    stats[5] = torque;
    if (status == DRILLID_OK && stats[3] > 0) status = DRILLID_NO_CONVERGENCE;
done:
    free(xhat);
    free(xnext);
    workspace_free(&work);
    return status;
}

/* Number of output columns, so Python can check it was built from the same driver. */
int drillid_output_columns(void) { return OUT_COLUMNS; }
