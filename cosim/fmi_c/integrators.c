/* Integrators embedded in every rehab-cosim FMU.
 *
 * solver = 1: Dormand-Prince 5(4) with embedded error estimate, mixed absolute/relative error
 *             control at the tolerance given at setup (FSAL, step size carried between
 *             communication steps, Hairer's starting step);
 * solver = 2: classical RK4 with rk4_substeps fixed sub-steps per communication step.
 */
#include <float.h>
#include <math.h>

#include "fmu_core.h"


static const char* state_name(int i) {
    for (int v = 0; v < MODEL_NVARS; ++v)
        if (model_variables[v].kind == VAR_STATE && model_variables[v].index == i)
            return model_variables[v].name;
    return "?";
}

static int rhs(Core* core, double t, const double* x, double* dx) {
    CoreState* s = &core->s;
    core->failure = model_derivatives(t, x, s->u, s->p, s->d, dx, core->w, core->iw);
    return core->failure != 0;
}

static int first_nonfinite(const double* v) {
    for (int i = 0; i < MODEL_NX; ++i)
        if (!isfinite(v[i])) return i;
    return -1;
}

static CoreStatus model_failed(Core* core, double t) {
    core_log(core, CORE_ERROR, "logStatusError", "%s at t = %.17g", core_failure(core->failure), t);
    return CORE_ERROR;
}

/* ------------------------------------------------------------------------ event location */

/* The dense output of the last step from (t, x) over h at theta in [0, 1]: Hairer's contd5
 * form x + theta (r1 + (1 - theta) (r2 + theta (r3 + (1 - theta) r4))); with r4 = 0 it is
 * the cubic Hermite interpolant (used after an RK4 step). */
static void dense_point(Core* core, const double* x, double theta, double* out) {
    double (*r)[MODEL_NX + 1] = core->dense;
    for (int i = 0; i < MODEL_NX; ++i)
        out[i] = x[i] + theta * (r[1][i] + (1.0 - theta) * (r[2][i] + theta * (r[3][i] +
                 (1.0 - theta) * r[4][i])));
}

/* Set the Hermite part of the dense output from the step's end values and slopes. */
static void hermite(Core* core, const double* x, const double* xn, const double* f0,
                    const double* f1, double h) {
    double (*r)[MODEL_NX + 1] = core->dense;
    for (int i = 0; i < MODEL_NX; ++i) {
        r[1][i] = xn[i] - x[i];
        r[2][i] = h * f0[i] - r[1][i];
        r[3][i] = r[1][i] - h * f1[i] - r[2][i];
        r[4][i] = 0.0;
    }
}

/* A relation changed its value in the step (t, x) -> (t + h, dense output at 1): bisect on
 * the dense output to the first point past the change (to the resolution of the time) and
 * stop there. */
static CoreStatus locate_event(Core* core, double t, double h, const double* x) {
    CoreState* s = &core->s;
    double lo = 0.0, hi = 1.0;
    double* xe = core->k[6];
    for (int n = 0; n < 200 && (hi - lo) * h > 4.0 * DBL_EPSILON * fmax(1.0, fabs(t)); ++n) {
        double mid = 0.5 * (lo + hi);
        dense_point(core, x, mid, xe);
        int crossed = core_crossed(core, t + mid * h, xe);
        if (crossed < 0) return model_failed(core, t + mid * h);
        if (crossed) hi = mid;
        else lo = mid;
    }
    dense_point(core, x, hi, xe);
    for (int i = 0; i < MODEL_NX; ++i) s->x[i] = xe[i];
    s->time = t + hi * h;
    return CORE_EVENT;
}

/* ------------------------------------------------------------------------------- RK4 */

static CoreStatus rk4(Core* core, double t_end) {
    CoreState* s = &core->s;
    double (*k)[MODEL_NX + 1] = core->k;
    double* xs = core->xs;
    const double h = (t_end - s->time) / s->substeps;
    double t = s->time;
    for (int n = 0; n < s->substeps; ++n) {
        if (rhs(core, t, s->x, k[0])) return model_failed(core, t);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = s->x[i] + 0.5 * h * k[0][i];
        if (rhs(core, t + 0.5 * h, xs, k[1])) return model_failed(core, t);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = s->x[i] + 0.5 * h * k[1][i];
        if (rhs(core, t + 0.5 * h, xs, k[2])) return model_failed(core, t);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = s->x[i] + h * k[2][i];
        if (rhs(core, t + h, xs, k[3])) return model_failed(core, t);
        for (int i = 0; i < MODEL_NX; ++i)
            core->xn[i] = s->x[i] + h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        int bad = first_nonfinite(core->xn);
        if (bad >= 0) {
            core_log(core, CORE_ERROR, "logStatusError", "state %s is not finite at t = %.17g "
                     "(RK4 step %g)", state_name(bad), t + h, h);
            return CORE_ERROR;
        }
        double t_next = (n + 1 == s->substeps) ? t_end : t + h;
        if (core_check_assertions(core, t_next, core->xn) != CORE_OK) return CORE_ERROR;
        int crossed = core_crossed(core, t_next, core->xn);
        if (crossed < 0) return model_failed(core, t_next);
        if (crossed) {
            if (rhs(core, t_next, core->xn, k[4])) return model_failed(core, t_next);
            hermite(core, s->x, core->xn, k[0], k[4], t_next - t);
            return locate_event(core, t, t_next - t, s->x);
        }
        for (int i = 0; i < MODEL_NX; ++i) s->x[i] = core->xn[i];
        t = t_next;
        s->time = t;
    }
    return CORE_OK;
}

/* ----------------------------------------------------------------------- Dormand-Prince */

static const double C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84},
};
/* Fifth-order weights minus the embedded fourth-order ones. */
static const double E[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200,
                            22.0 / 525, -1.0 / 40};

static double error_norm(const double* err, const double* x, const double* xn, double tol) {
    double sum = 0.0;
    for (int i = 0; i < MODEL_NX; ++i) {
        double scale = tol + tol * fmax(fabs(x[i]), fabs(xn[i]));
        double e = err[i] / scale;
        sum += e * e;
    }
    return sqrt(sum / MODEL_NX);
}

/* Hairer, Norsett & Wanner, Solving ODEs I, II.4: a first step from two derivative evaluations.
 * Not capped by the communication interval (the loop shortens the last step to it): the step
 * size is carried to the next interval, and a first interval of 1e-15 s must not set it. */
static double starting_step(Core* core, double t, const double* f0) {
    CoreState* s = &core->s;
    double d0 = 0, d1 = 0, d2 = 0, h0, h1;
    for (int i = 0; i < MODEL_NX; ++i) {
        double scale = s->tolerance + s->tolerance * fabs(s->x[i]);
        d0 += (s->x[i] / scale) * (s->x[i] / scale);
        d1 += (f0[i] / scale) * (f0[i] / scale);
    }
    d0 = sqrt(d0 / MODEL_NX);
    d1 = sqrt(d1 / MODEL_NX);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    for (int i = 0; i < MODEL_NX; ++i) core->xs[i] = s->x[i] + h0 * f0[i];
    if (rhs(core, t + h0, core->xs, core->xn) || first_nonfinite(core->xn) >= 0) return h0 * 1e-3;
    for (int i = 0; i < MODEL_NX; ++i) {
        double scale = s->tolerance + s->tolerance * fabs(s->x[i]);
        double e = (core->xn[i] - f0[i]) / scale;
        d2 += e * e;
    }
    d2 = sqrt(d2 / MODEL_NX) / h0;
    h1 = (fmax(d1, d2) <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / 5);
    return fmin(100 * h0, h1);
}

/* Hairer's dense output coefficients of Dormand-Prince 5(4) (contd5). */
static const double D[7] = {-12715105075.0 / 11282082432.0, 0.0, 87487479700.0 / 32700410799.0,
                            -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                            -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0};

static void dopri5_dense(Core* core, const double* x, const double* xn, double h) {
    double (*k)[MODEL_NX + 1] = core->k;
    hermite(core, x, xn, k[0], k[6], h);
    for (int i = 0; i < MODEL_NX; ++i) {
        double acc = 0.0;
        for (int j = 0; j < 7; ++j) acc += D[j] * k[j][i];
        core->dense[4][i] = h * acc;
    }
}

static CoreStatus dopri5(Core* core, double t_end) {
    CoreState* s = &core->s;
    double (*k)[MODEL_NX + 1] = core->k;
    double* xs = core->xs;
    double* xn = core->xn;
    double err[MODEL_NX + 1];
    double t = s->time;
    double h = s->h;

    if (rhs(core, t, s->x, k[0])) return model_failed(core, t);
    if (first_nonfinite(k[0]) >= 0) {
        core_log(core, CORE_ERROR, "logStatusError", "derivative of %s is not finite at t = %.17g",
                 state_name(first_nonfinite(k[0])), t);
        return CORE_ERROR;
    }
    if (!(h > 0.0)) h = starting_step(core, t, k[0]);

    for (int steps = 0; t < t_end; ++steps) {
        double remaining = t_end - t;
        int last = h >= remaining * (1.0 - 1e-12);
        double hs = last ? remaining : h;
        /* A communication interval that is itself tiny is taken in one step (its error is
         * tiny too); only a step the error control shrank below the resolution fails. */
        if (steps >= CORE_MAX_STEPS || (!last && hs <= 16.0 * DBL_EPSILON * fmax(fabs(t), 1.0))) {
            core_log(core, CORE_DISCARD, "logStatusDiscard",
                     "Dormand-Prince cannot meet the tolerance %g: %s at t = %.17g (step %g); "
                     "the state is kept at t = %.17g", s->tolerance,
                     steps >= CORE_MAX_STEPS ? "too many steps" : "step size underflow", t, hs, t);
            s->h = 0.0; /* the next interval starts afresh, not from the failed step size */
            return CORE_DISCARD;
        }
        for (int stage = 1; stage < 7; ++stage) {
            for (int i = 0; i < MODEL_NX; ++i) {
                double acc = 0.0;
                for (int j = 0; j < stage; ++j) acc += A[stage][j] * k[j][i];
                xs[i] = s->x[i] + hs * acc;
            }
            if (rhs(core, t + C[stage] * hs, xs, k[stage])) return model_failed(core, t);
        }
        /* xs now holds the fifth-order solution (stage 7 is evaluated there: FSAL). */
        for (int i = 0; i < MODEL_NX; ++i) {
            xn[i] = xs[i];
            err[i] = 0.0;
            for (int j = 0; j < 7; ++j) err[i] += hs * E[j] * k[j][i];
        }
        double norm = error_norm(err, s->x, xn, s->tolerance);
        if (!isfinite(norm)) norm = 1e10; /* a stage left the domain: retry smaller */
        double factor = norm == 0.0 ? 5.0 : fmin(5.0, fmax(0.2, 0.9 * pow(norm, -0.2)));
        if (norm <= 1.0) {
            double t_next = last ? t_end : t + hs;
            if (core_check_assertions(core, t_next, xn) != CORE_OK) return CORE_ERROR;
            int crossed = core_crossed(core, t_next, xn);
            if (crossed < 0) return model_failed(core, t_next);
            if (crossed) {
                dopri5_dense(core, s->x, xn, hs);
                for (int i = 0; i < MODEL_NX; ++i) xs[i] = s->x[i];
                s->h = hs;
                return locate_event(core, t, hs, xs);
            }
            t = t_next;
            for (int i = 0; i < MODEL_NX; ++i) {
                s->x[i] = xn[i];
                k[0][i] = k[6][i];
            }
            s->time = t;
            if (!last || factor < 1.0) h = hs * factor;
        } else {
            h = hs * fmin(1.0, factor);
        }
    }
    s->h = h;
    return CORE_OK;
}

CoreStatus integrate(Core* core, double t_end) {
    if (MODEL_NX == 0) { /* relations on time only: located on time */
        double t = core->s.time;
        int crossed = core_crossed(core, t_end, core->s.x);
        if (crossed < 0) return model_failed(core, t_end);
        if (crossed) return locate_event(core, t, t_end - t, core->s.x);
        core->s.time = t_end;
        return CORE_OK;
    }
    return core->s.solver == SOLVER_RK4 ? rk4(core, t_end) : dopri5(core, t_end);
}
