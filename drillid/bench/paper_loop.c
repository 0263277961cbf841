/* Hand-written reference of the paper's time stepping, for benchmark case B1.
 *
 * Benchmark B1 compares drillid's integrator (CasADi-generated kernels called by
 * drillid/simulate/driver.c) with this file. Nothing here comes from drillid's code generation
 * or driver: the scheme, the bit-rock law, its derivative and the torque solver are written out
 * by hand with plain loops over the modes, so an error in drillid's symbolic kernels or in its
 * driver shows up as a disagreement instead of being reproduced.
 *
 * Model (reduced string in the frame rotating with the top drive, unit modal masses):
 *
 *     q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = phi_i T        (constant top speed Omega)
 *     bit speed w = Omega + sum_i phi_i q_i',  bit acceleration a = sum_i phi_i q_i''
 *
 * T is the torque the rock applies to the string, T = -tob, with the paper's law (Eq. 11-12)
 *
 *     tob(w, a) = -b0 (tanh(b1 w) + S(w) (1 + beta1 tanh(beta2 a))),
 *     S(w) = b2 w^b4 / (1 + b3 w^b5) for w > 0, and 0 for w <= 0.
 *
 * Scheme (the paper's modified, semi-implicit Euler), step n -> n + 1:
 *
 *     q_i''(n+1) = -omega_i^2 q_i(n) - 2 zeta_i omega_i q_i'(n) + phi_i T(n+1)
 *     q_i'(n+1)  = q_i'(n) + dt q_i''(n+1)
 *     q_i(n+1)   = q_i(n) + dt q_i'(n+1)
 *
 * The torque T(n+1) is implicit: the hysteresis factor needs the end-of-step acceleration,
 * which contains T(n+1) itself. Splitting off the known part of the modal acceleration,
 * A_i = -omega_i^2 q_i(n) - 2 zeta_i omega_i q_i'(n), gives
 *
 *     w(T) = Omega + sum phi_i (q_i'(n) + dt A_i) + dt P T,   a(T) = sum phi_i A_i + P T,
 *
 * with P = sum phi_i^2, and the scalar equation R(T) = T + tob(w(T), a(T)) = 0. R rises with
 * T (tob rises with speed through the Coulomb term and with acceleration through the
 * hysteresis), so the root is unique; it is found by Newton's method kept inside a bracket.
 */
#include <math.h>
#include <stdlib.h>

/* Status codes returned to Python (paper_loop.py maps them to drillid's exceptions). */
#define PAPER_OK 0
#define PAPER_NO_CONVERGENCE 1
#define PAPER_BLOWUP 2
#define PAPER_NONFINITE 3
#define PAPER_BAD_ALLOC 4

/* Number of entries of the statistics vector written by paper_loop_run. */
#define PAPER_STATS 4

typedef struct {
    double b0, b1, b2, b3, b4, b5, beta1, beta2;
} paper_law;

/* The speed term S(w) and its derivative dS/dw. */
static double speed_term(const paper_law *law, double w, double *slope) {
    double log_w, p4, p5, denominator, value;
    if (!(w > 0.0)) {
        /* The law is not defined for a bit turning backwards (w^b4 has no real value): the
         * speed term is zero there, as in drillid, so only the Coulomb term resists. */
        *slope = 0.0;
        return 0.0;
    }
    /* One logarithm serves both powers (two pow calls cost about twice as much). */
    log_w = log(w);
    p4 = exp(law->b4 * log_w);
    p5 = exp(law->b5 * log_w);
    denominator = 1.0 + law->b3 * p5;
    value = law->b2 * p4 / denominator;
    /* dS/dw = S / w (b4 - b3 b5 w^b5 / (1 + b3 w^b5)), from the quotient rule. */
    *slope = value * (law->b4 - law->b3 * law->b5 * p5 / denominator) / w;
    return value;
}

/* R(T) = T + tob(w* + c_w T, a* + c_a T). Writes dR/dT and tob at T. */
static double torque_residual(const paper_law *law, double torque, double w_star,
                              double a_star, double c_w, double c_a, double *derivative,
                              double *tob_out) {
    double w = w_star + c_w * torque;
    double a = a_star + c_a * torque;
    double s_slope;
    double s = speed_term(law, w, &s_slope);
    double coulomb = tanh(law->b1 * w);
    double switching = tanh(law->beta2 * a);
    double factor = 1.0 + law->beta1 * switching;
    double scale = -law->b0;
    double tob = scale * (coulomb + s * factor);
    double dtob_dw = scale * (law->b1 * (1.0 - coulomb * coulomb) + s_slope * factor);
    double dtob_da = scale * s * law->beta1 * law->beta2 * (1.0 - switching * switching);
    *derivative = 1.0 + c_w * dtob_dw + c_a * dtob_da;
    *tob_out = tob;
    return torque + tob;
}

/* Solve R(T) = 0 from the guess *torque (the previous step's torque).
 *
 * Every evaluated iterate narrows a bracket [lo, hi] by the sign of R (R is increasing). A
 * Newton step is taken when it lands strictly inside the bracket and the previous step at
 * least halved |R|; otherwise the step is a bisection, or, while one side of the bracket is
 * still open, the fixed-point step T <- -tob(T): since tob grows with T, that step lands on the
 * far side of the root and closes the bracket. Near the kink of the law at w = 0 (dS/dw is
 * unbounded for w -> 0+) Newton steps from the steep side barely move; the halving test hands
 * those over to bisection, so the iteration can neither creep nor cycle. (A test on the bracket
 * width would be wrong here: Newton converging from one side leaves the far end in place.)
 *
 * Returns the status; *evaluations receives the number of residual evaluations. */
static int solve_torque(const paper_law *law, double *torque, double w_star, double a_star,
                        double c_w, double c_a, double rtol, int max_evaluations,
                        int *evaluations) {
    double t = *torque, lo = -HUGE_VAL, hi = HUGE_VAL, previous = HUGE_VAL;
    int count = 0;
    while (count < max_evaluations) {
        double derivative, tob, next;
        double r = torque_residual(law, t, w_star, a_star, c_w, c_a, &derivative, &tob);
        ++count;
        if (!isfinite(r)) {
            /* Only a closed bracket lets us step away from a point where the law overflows. */
            if (!(isfinite(lo) && isfinite(hi))) {
                *evaluations = count;
                *torque = t;
                return PAPER_NONFINITE;
            }
            next = 0.5 * (lo + hi);
        } else {
            if (fabs(r) <= rtol * (1.0 + fabs(t))) {
                *evaluations = count;
                *torque = t;
                return PAPER_OK;
            }
            if (r > 0.0) hi = t; else lo = t;
            next = (derivative > 0.0 && isfinite(derivative)) ? t - r / derivative : NAN;
            if (!(next > lo && next < hi) || fabs(r) > 0.5 * previous) {
                next = (isfinite(lo) && isfinite(hi)) ? 0.5 * (lo + hi) : -tob;
            }
            previous = fabs(r);
        }
        if (next == t) {
            /* The bracket is down to adjacent doubles: no closer root exists. */
            *evaluations = count;
            *torque = t;
            return PAPER_OK;
        }
        t = next;
    }
    *evaluations = count;
    *torque = t;
    return PAPER_NO_CONVERGENCE;
}

/* Run n_steps steps of size dt of the m-mode model from (q, p) (both updated in place).
 *
 * omega_n, zeta, phi: natural angular frequencies, damping ratios and mode shapes at the bit
 * (m each); top_speed: constant Omega; law_values: b0..b5, beta1, beta2; rtol and
 * max_evaluations: tolerance |R| <= rtol (1 + |T|) and largest residual evaluations per step;
 * speed_limit: |w| beyond which the run has blown up.
 *
 * out_speed receives n_out bit speeds at times j * out_dt (j = 0 .. n_out - 1), linear in time
 * between the steps around each output time.
 *
 * stats[0] residual evaluations over all steps, stats[1] largest count in one step,
 * stats[2] step at which the run failed (-1 if none; 0 is the initial state), stats[3] last
 * torque. */
int paper_loop_run(int m, const double *omega_n, const double *zeta, const double *phi,
                   double *q, double *p, double top_speed, const double *law_values,
                   double dt, long n_steps, double rtol, int max_evaluations,
                   double speed_limit, long n_out, double out_dt, double *out_speed,
                   double *stats) {
    paper_law law;
    double *stiffness, *damping, *known;
    double phi_squared = 0.0, torque = 0.0, w_prev, w_star, a_star, speed, t_prev;
    long n, j = 0;
    int i, count, status = PAPER_OK;

    law.b0 = law_values[0];
    law.b1 = law_values[1];
    law.b2 = law_values[2];
    law.b3 = law_values[3];
    law.b4 = law_values[4];
    law.b5 = law_values[5];
    law.beta1 = law_values[6];
    law.beta2 = law_values[7];
    stats[0] = 0.0;
    stats[1] = 0.0;
    stats[2] = -1.0;
    stats[3] = 0.0;

    stiffness = (double *)malloc(sizeof(double) * (size_t)m);
    damping = (double *)malloc(sizeof(double) * (size_t)m);
    known = (double *)malloc(sizeof(double) * (size_t)m);
    if (!stiffness || !damping || !known) {
        free(stiffness);
        free(damping);
        free(known);
        return PAPER_BAD_ALLOC;
    }
    for (i = 0; i < m; ++i) {
        stiffness[i] = omega_n[i] * omega_n[i];
        damping[i] = 2.0 * zeta[i] * omega_n[i];
        phi_squared += phi[i] * phi[i];
    }

    /* Initial state: the speed is set by the modal velocities alone; the torque there (an
     * instantaneous problem, no step: c_w = 0) only serves as the first step's guess. */
    w_prev = top_speed;
    a_star = 0.0;
    for (i = 0; i < m; ++i) {
        w_prev += phi[i] * p[i];
        a_star += phi[i] * (-stiffness[i] * q[i] - damping[i] * p[i]);
    }
    status = solve_torque(&law, &torque, w_prev, a_star, 0.0, phi_squared, rtol,
                          max_evaluations, &count);
    if (status != PAPER_OK) {
        stats[2] = 0.0;
        goto done;
    }
    while (j < n_out && j * out_dt <= 1e-9 * dt) out_speed[j++] = w_prev;

    t_prev = 0.0;
    for (n = 1; n <= n_steps; ++n) {
        double t = n * dt;
        /* Known part of the modal accelerations, and the torque-free end-of-step kinematics. */
        w_star = top_speed;
        a_star = 0.0;
        for (i = 0; i < m; ++i) {
            known[i] = -stiffness[i] * q[i] - damping[i] * p[i];
            w_star += phi[i] * (p[i] + dt * known[i]);
            a_star += phi[i] * known[i];
        }
        status = solve_torque(&law, &torque, w_star, a_star, dt * phi_squared, phi_squared,
                              rtol, max_evaluations, &count);
        stats[0] += count;
        if (count > stats[1]) stats[1] = count;
        if (status != PAPER_OK) {
            stats[2] = (double)n;
            break;
        }
        /* Velocities first with the new torque, then positions with the new velocities. */
        speed = top_speed;
        for (i = 0; i < m; ++i) {
            double acceleration = known[i] + phi[i] * torque;
            p[i] += dt * acceleration;
            q[i] += dt * p[i];
            speed += phi[i] * p[i];
        }
        if (!isfinite(speed) || fabs(speed) > speed_limit || !isfinite(torque)) {
            status = PAPER_BLOWUP;
            stats[2] = (double)n;
            break;
        }
        /* Output times in (t_prev, t]: linear between the two steps around them. */
        while (j < n_out && j * out_dt <= t + 1e-9 * dt) {
            double fraction = (j * out_dt - t_prev) / dt;
            out_speed[j] = w_prev + fraction * (speed - w_prev);
            ++j;
        }
        w_prev = speed;
        t_prev = t;
    }
done:
    stats[3] = torque;
    free(stiffness);
    free(damping);
    free(known);
    return status;
}

/* Length of the statistics vector, so Python can check it loaded this file's library. */
int paper_loop_stats_length(void) { return PAPER_STATS; }
