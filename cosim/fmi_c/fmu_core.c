/* rehab-cosim FMU core: instance life cycle, variable access, FMU state, communication steps. */
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { CACHE_XDOT = 1, CACHE_Y = 2, CACHE_Z = 4, CACHE_C = 8, CACHE_IND = 16 };

#define SERIAL_MAGIC 0x52434f53u /* "RCOS" */

typedef struct {
    unsigned int magic;
    unsigned int size;
    char token[64];
} SerialHeader;

/* ------------------------------------------------------------------ life cycle, logging */

static void set_defaults(Core* core) {
    CoreState* s = &core->s;
    memset(s, 0, sizeof(*s));
    memcpy(s->p, model_parameter_defaults, sizeof(s->p));
    memcpy(s->u, model_input_starts, sizeof(s->u));
    s->solver = SOLVER_DOPRI5;
    s->substeps = 1;
    s->tolerance = MODEL_DEFAULT_TOLERANCE;
    s->mode = MODE_INSTANTIATED;
    core->cache_valid = 0;
    if (model_start_states(s->p, s->x, core->w, core->iw) != 0) {
        memset(s->x, 0, sizeof(s->x));
    }
    if (model_start_discrete(s->p, s->d, core->w, core->iw) != 0) {
        memset(s->d, 0, sizeof(s->d));
    }
}

Core* core_new(const char* name, CoreLogger logger, void* logger_env, int logging_on,
               int model_exchange) {
    Core* core = (Core*)calloc(1, sizeof(Core));
    if (!core) return NULL;
    core->name = (char*)malloc(strlen(name ? name : "") + 1);
    if (!core->name) {
        free(core);
        return NULL;
    }
    strcpy(core->name, name ? name : "");
    core->logger = logger;
    core->logger_env = logger_env;
    core->logging_on = logging_on;
    core->model_exchange = model_exchange;
    set_defaults(core);
    return core;
}

void core_free(Core* core) {
    if (!core) return;
    free(core->name);
    free(core);
}

void core_reset(Core* core) { set_defaults(core); }

void core_log(Core* core, CoreStatus status, const char* category, const char* fmt, ...) {
    char message[512];
    va_list args;
    if (!core || !core->logger) return;
    if (status == CORE_OK && !core->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof(message), fmt, args);
    va_end(args);
    for (char* c = message; *c; ++c) {
        if (*c == '%') *c = '?'; /* FMI 2 loggers treat the message as a format string */
    }
    core->logger(core->logger_env, status, category, message);
}

static const char* category_of(CoreStatus status) {
    switch (status) {
        case CORE_OK: return "logInfo";
        case CORE_WARNING: return "logStatusWarning";
        case CORE_DISCARD: return "logStatusDiscard";
        default: return "logStatusError";
    }
}

#define FAIL(core, status, ...) \
    (core_log((core), (status), category_of(status), __VA_ARGS__), (status))

static const char* mode_name(Mode mode) {
    switch (mode) {
        case MODE_INSTANTIATED: return "instantiated";
        case MODE_INITIALIZATION: return "initialization mode";
        case MODE_STEP: return "step mode";
        case MODE_TERMINATED: return "terminated";
        case MODE_EVENT: return "event mode";
        case MODE_CONTINUOUS: return "continuous-time mode";
        default: return "error state (call reset or set a saved FMU state)";
    }
}

CoreStatus core_check_mode(Core* core, int modes, const char* function) {
    if (!core) return CORE_ERROR;
    if (core->s.mode & modes) return CORE_OK;
    return FAIL(core, CORE_ERROR, "%s: not allowed in %s", function, mode_name(core->s.mode));
}

/* ----------------------------------------------------------------------- initialisation */

static CoreStatus start_events(Core* core);

CoreStatus core_setup(Core* core, int tolerance_defined, double tolerance, double start_time) {
    if (!isfinite(start_time)) return FAIL(core, CORE_ERROR, "start time is not finite");
    if (tolerance_defined) {
        if (!(tolerance > 0.0 && tolerance < 1.0))
            return FAIL(core, CORE_ERROR, "tolerance %g is not in (0, 1)", tolerance);
        core->s.tolerance = tolerance;
    }
    core->s.time = start_time;
    core->s.last_successful_time = start_time;
    core->cache_valid = 0;
    return CORE_OK;
}

CoreStatus core_enter_initialization(Core* core) {
    core->s.mode = MODE_INITIALIZATION;
    return CORE_OK;
}

CoreStatus core_exit_initialization(Core* core) {
    CoreState* s = &core->s;
    double x0[MODEL_NX + 1];
    if (model_start_states(s->p, x0, core->w, core->iw) != 0)
        return FAIL(core, CORE_ERROR, "start values could not be evaluated");
    for (int i = 0; i < MODEL_NX; ++i) {
        if (!s->x_set[i]) s->x[i] = x0[i];
        if (!isfinite(s->x[i]))
            return FAIL(core, CORE_ERROR, "start value of state %d is not finite", i);
    }
    if (MODEL_HAS_INITIAL_EQUATIONS) {
        int rc = model_initial_states(s->time, s->x, s->u, s->p, x0, core->w, core->iw);
        if (rc != 0)
            return FAIL(core, CORE_ERROR, "%s at t = %.17g", rc == MODEL_INIT_FAILED
                        ? "the initial equations could not be solved (Newton's method did not "
                          "converge from the start values)" : core_failure(rc), s->time);
        memcpy(s->x, x0, sizeof(s->x));
    }
    s->h = 0.0;
    s->last_successful_time = s->time;
    core->cache_valid = 0;
    if (start_events(core) != CORE_OK) return CORE_ERROR;
    s->mode = core->model_exchange ? MODE_EVENT : MODE_STEP;
    return CORE_OK;
}

/* ------------------------------------------------------------------------------- events */

#define MAX_EVENT_ITERATIONS 100

/* Discrete start values, the first sample ticks, and the event iteration of initialisation
 * (initial() true; other when-conditions take their values without firing). Samples that
 * tick at the start time do so in the first event mode (Model Exchange) or at the start of
 * the first step (Co-Simulation), with the inputs set for it. */
static CoreStatus start_events(Core* core) {
    CoreState* s = &core->s;
    double start[MODEL_NS + 1];
    int x_changed = 0;
    if (MODEL_ND == 0) return CORE_OK;
    if (model_start_discrete(s->p, s->d, core->w, core->iw) != 0 ||
        model_samples(s->p, start, s->sample_interval, core->w, core->iw) != 0)
        return FAIL(core, CORE_ERROR, "discrete start values or sample times could not be evaluated");
    for (int k = 0; k < MODEL_NS; ++k) {
        double interval = s->sample_interval[k];
        if (!(interval > 0.0) || !isfinite(interval) || !isfinite(start[k]))
            return FAIL(core, CORE_ERROR, "sample %d: start %g and interval %g must be finite and "
                        "the interval positive", k + 1, start[k], interval);
        s->sample_count[k] = fmax(ceil((s->time - start[k]) / interval - 1e-9), 0.0);
        s->sample_start[k] = start[k];
        s->next_sample[k] = start[k] + s->sample_count[k] * interval;
    }
    return core_event_iteration(core, 1, 0, &x_changed);
}

static int sample_due(const CoreState* s, int k) {
    return s->next_sample[k] <= s->time + 1e-12 * fmax(1.0, fabs(s->time));
}

CoreStatus core_event_iteration(Core* core, int initial, int ticks, int* x_changed) {
    CoreState* s = &core->s;
    double samples[MODEL_NS + 1] = {0};
    int ticking = 0;
    if (MODEL_ND == 0) return core_check_assertions(core, s->time, s->x);
    for (int k = 0; k < MODEL_NS; ++k) {
        samples[k] = ticks && sample_due(s, k);
        ticking |= samples[k] != 0.0;
    }
    /* Iterate with the ticking samples true, then with them false again (sample() is true
     * at its event instant only), each to a fixed point. */
    for (int pass = 0; pass < (ticking ? 2 : 1); ++pass) {
        int n = 0;
        for (;; ++n) {
            int changed = 0;
            if (n == MAX_EVENT_ITERATIONS)
                return FAIL(core, CORE_ERROR, "the event iteration at t = %.17g does not converge "
                            "in %d steps (when-equations that trigger each other?)", s->time,
                            MAX_EVENT_ITERATIONS);
            if (model_update(s->time, s->x, s->u, s->p, s->d, samples, initial, core->xn,
                             core->d_next, core->w, core->iw) != 0)
                return FAIL(core, CORE_ERROR, "the event equations could not be evaluated at "
                            "t = %.17g", s->time);
            for (int i = 0; i < MODEL_NX; ++i) {
                if (!isfinite(core->xn[i]))
                    return FAIL(core, CORE_ERROR, "reinit makes state %d %g at t = %.17g", i,
                                core->xn[i], s->time);
                if (core->xn[i] != s->x[i]) {
                    s->x[i] = core->xn[i];
                    changed = *x_changed = 1;
                }
            }
            for (int i = 0; i < MODEL_ND; ++i) {
                if (!isfinite(core->d_next[i]))
                    return FAIL(core, CORE_ERROR, "discrete variable %d becomes %g at t = %.17g",
                                i, core->d_next[i], s->time);
                if (core->d_next[i] != s->d[i]) {
                    s->d[i] = core->d_next[i];
                    changed = 1;
                }
            }
            core->cache_valid = 0;
            if (!changed) break;
        }
        for (int k = 0; k < MODEL_NS; ++k) samples[k] = 0.0;
    }
    if (core_check_assertions(core, s->time, s->x) != CORE_OK) return CORE_ERROR;
    for (int k = 0; k < MODEL_NS; ++k) /* ticks from the start, not summed: no drift */
        while (ticks && sample_due(s, k)) {
            s->sample_count[k] += 1.0;
            s->next_sample[k] = s->sample_start[k] + s->sample_count[k] * s->sample_interval[k];
        }
    return CORE_OK;
}

CoreStatus core_check_assertions(Core* core, double t, const double* x) {
    CoreState* s = &core->s;
    if (MODEL_NA == 0) return CORE_OK;
    if (model_assertions(t, x, s->u, s->p, s->d, core->hold, core->w, core->iw) != 0)
        return FAIL(core, CORE_ERROR, "the assertions could not be evaluated at t = %.17g", t);
    for (int k = 0; k < MODEL_NA; ++k)
        if (core->hold[k] == 0.0)
            return FAIL(core, CORE_ERROR, "assertion failed at t = %.17g: %s", t,
                        model_assertion_messages[k]);
    return CORE_OK;
}

int core_next_event_time(Core* core, double* t) {
    int defined = 0;
    for (int k = 0; k < MODEL_NS; ++k) {
        if (!defined || core->s.next_sample[k] < *t) *t = core->s.next_sample[k];
        defined = 1;
    }
    return defined;
}

static int relation_holds(int op, double z) {
    switch (op) {
        case 0: return z < 0.0;
        case 1: return z <= 0.0;
        case 2: return z > 0.0;
        default: return z >= 0.0;
    }
}

int core_crossed(Core* core, double t, const double* x) {
    CoreState* s = &core->s;
    if (MODEL_NR == 0) return 0;
    core->failure = model_indicators(t, x, s->u, s->p, s->d, core->ind, core->w, core->iw);
    if (core->failure != 0) return -1;
    for (int k = 0; k < MODEL_NR; ++k)
        if (relation_holds(model_relation_ops[k], core->ind[k]) != (s->d[model_relation_flags[k]] != 0.0))
            return 1;
    return 0;
}

CoreStatus core_terminate(Core* core) {
    core->s.mode = MODE_TERMINATED;
    return CORE_OK;
}

const char* core_failure(int rc) {
    return rc == MODEL_LOOP_FAILED
        ? "the Newton iteration of a nonlinear algebraic loop did not converge"
        : "model equations could not be evaluated";
}

/* ------------------------------------------------------------------------ variable access */

static const VarInfo* lookup(Core* core, unsigned int vr, const char* function) {
    if (vr >= MODEL_NVARS) {
        core_log(core, CORE_ERROR, "logStatusError", "%s: unknown value reference %u", function, vr);
        return NULL;
    }
    return &model_variables[vr];
}

static int is_integer(VarKind kind) { return kind == VAR_SOLVER || kind == VAR_SUBSTEPS; }

static CoreStatus refresh(Core* core, int what) {
    CoreState* s = &core->s;
    int rc = 0;
    if (core->cache_valid & what) return CORE_OK;
    if (what == CACHE_XDOT) rc = model_derivatives(s->time, s->x, s->u, s->p, s->d, core->xdot, core->w, core->iw);
    if (what == CACHE_Y) rc = model_outputs(s->time, s->x, s->u, s->p, s->d, core->y, core->w, core->iw);
    if (what == CACHE_Z) rc = model_locals(s->time, s->x, s->u, s->p, s->d, core->z, core->w, core->iw);
    if (what == CACHE_IND) rc = model_indicators(s->time, s->x, s->u, s->p, s->d, core->ind, core->w, core->iw);
    if (what == CACHE_C) rc = model_calculated_parameters(s->p, core->c, core->w, core->iw);
    if (rc != 0) return FAIL(core, CORE_ERROR, "%s at t = %.17g", core_failure(rc), s->time);
    core->cache_valid |= what;
    return CORE_OK;
}

CoreStatus core_get_real(Core* core, const unsigned int vr[], size_t n, double value[]) {
    for (size_t k = 0; k < n; ++k) {
        const VarInfo* v = lookup(core, vr[k], "get real");
        CoreStatus status = CORE_OK;
        if (!v) return CORE_ERROR;
        switch (v->kind) {
            case VAR_TIME: value[k] = core->s.time; break;
            case VAR_STATE: value[k] = core->s.x[v->index]; break;
            case VAR_INPUT: value[k] = core->s.u[v->index]; break;
            case VAR_PARAMETER: value[k] = core->s.p[v->index]; break;
            case VAR_DERIVATIVE:
                status = refresh(core, CACHE_XDOT);
                value[k] = core->xdot[v->index];
                break;
            case VAR_OUTPUT:
                status = refresh(core, CACHE_Y);
                value[k] = core->y[v->index];
                break;
            case VAR_LOCAL:
                status = refresh(core, CACHE_Z);
                value[k] = core->z[v->index];
                break;
            case VAR_CALCULATED:
                status = refresh(core, CACHE_C);
                value[k] = core->c[v->index];
                break;
            case VAR_DISCRETE: value[k] = core->s.d[v->index]; break;
            case VAR_INDICATOR:
                status = refresh(core, CACHE_IND);
                value[k] = core->ind[v->index]; /* (without Model Exchange's hysteresis) */
                break;
            default:
                return FAIL(core, CORE_ERROR, "get real: %s (value reference %u) is not a Real",
                            v->name, vr[k]);
        }
        if (status != CORE_OK) return status;
    }
    return CORE_OK;
}

static CoreStatus check_settable(Core* core, const VarInfo* v, unsigned int vr) {
    int before_step = core->s.mode & (MODE_INSTANTIATED | MODE_INITIALIZATION);
    int allowed;
    switch (v->kind) {
        case VAR_INPUT: allowed = core->s.mode & (MODE_INSTANTIATED | MODE_INITIALIZATION | MODES_RUNNING); break;
        case VAR_PARAMETER: allowed = before_step || (v->tunable && (core->s.mode & (MODE_STEP | MODE_EVENT))); break;
        case VAR_STATE: allowed = before_step; break;
        case VAR_SOLVER:
        case VAR_SUBSTEPS: allowed = before_step || core->s.mode == MODE_STEP; break;
        default:
            return FAIL(core, CORE_ERROR, "set: %s (value reference %u) is computed by the model "
                        "and cannot be set", v->name, vr);
    }
    if (!allowed)
        return FAIL(core, CORE_ERROR, "set: %s (value reference %u) cannot be set in %s",
                    v->name, vr, mode_name(core->s.mode));
    return CORE_OK;
}

CoreStatus core_set_real(Core* core, const unsigned int vr[], size_t n, const double value[]) {
    /* Check everything first, so that a refused call changes nothing. */
    for (size_t k = 0; k < n; ++k) {
        const VarInfo* v = lookup(core, vr[k], "set real");
        if (!v) return CORE_ERROR;
        if (is_integer(v->kind))
            return FAIL(core, CORE_ERROR, "set real: %s (value reference %u) is an Integer", v->name, vr[k]);
        if (check_settable(core, v, vr[k]) != CORE_OK) return CORE_ERROR;
        if (!isfinite(value[k]))
            return FAIL(core, CORE_ERROR, "set real: value of %s (value reference %u) is not finite "
                        "at t = %.17g", v->name, vr[k], core->s.time);
    }
    for (size_t k = 0; k < n; ++k) {
        const VarInfo* v = &model_variables[vr[k]];
        if (v->kind == VAR_INPUT) core->s.u[v->index] = value[k];
        if (v->kind == VAR_PARAMETER) core->s.p[v->index] = value[k];
        if (v->kind == VAR_STATE) {
            core->s.x[v->index] = value[k];
            core->s.x_set[v->index] = 1;
        }
    }
    core->cache_valid = 0;
    return CORE_OK;
}

CoreStatus core_get_integer(Core* core, const unsigned int vr[], size_t n, int value[]) {
    for (size_t k = 0; k < n; ++k) {
        const VarInfo* v = lookup(core, vr[k], "get integer");
        if (!v) return CORE_ERROR;
        if (v->kind == VAR_SOLVER) value[k] = core->s.solver;
        else if (v->kind == VAR_SUBSTEPS) value[k] = core->s.substeps;
        else return FAIL(core, CORE_ERROR, "get integer: %s (value reference %u) is a Real", v->name, vr[k]);
    }
    return CORE_OK;
}

CoreStatus core_set_integer(Core* core, const unsigned int vr[], size_t n, const int value[]) {
    for (size_t k = 0; k < n; ++k) {
        const VarInfo* v = lookup(core, vr[k], "set integer");
        if (!v) return CORE_ERROR;
        if (!is_integer(v->kind))
            return FAIL(core, CORE_ERROR, "set integer: %s (value reference %u) is a Real", v->name, vr[k]);
        if (check_settable(core, v, vr[k]) != CORE_OK) return CORE_ERROR;
        if (v->kind == VAR_SOLVER && value[k] != SOLVER_DOPRI5 && value[k] != SOLVER_RK4)
            return FAIL(core, CORE_ERROR, "set integer: solver must be 1 (Dormand-Prince 5(4)) or "
                        "2 (RK4), not %d", value[k]);
        if (v->kind == VAR_SUBSTEPS && (value[k] < 1 || value[k] > CORE_MAX_STEPS))
            return FAIL(core, CORE_ERROR, "set integer: rk4_substeps must be between 1 and %d, "
                        "not %d", CORE_MAX_STEPS, value[k]);
    }
    for (size_t k = 0; k < n; ++k) {
        if (model_variables[vr[k]].kind == VAR_SOLVER) core->s.solver = value[k];
        else core->s.substeps = value[k];
    }
    return CORE_OK;
}

CoreStatus core_no_variables(Core* core, size_t n, const char* type) {
    if (n == 0) return CORE_OK;
    return FAIL(core, CORE_ERROR, "the model has no %s variables", type);
}

/* ---------------------------------------------------------------------- communication step */

CoreStatus core_do_step(Core* core, double t, double h) {
    CoreState* s = &core->s;
    double t_end = t + h;
    CoreStatus status;
    if (!(h > 0.0) || !isfinite(h))
        return FAIL(core, CORE_ERROR, "do step: communication step size %g at t = %.17g must be "
                    "positive and finite", h, t);
    if (!isfinite(t) || fabs(t - s->time) > 1e-9 * fmax(1.0, fabs(s->time)))
        return FAIL(core, CORE_ERROR, "do step: communication point %.17g does not match the "
                    "FMU time %.17g", t, s->time);
    if (!isfinite(t_end))
        return FAIL(core, CORE_ERROR, "do step: t + h = %.17g + %g overflows", t, h);
    if (t_end == t)
        return FAIL(core, CORE_ERROR, "do step: step size %g is below the resolution of the time "
                    "%.17g (t + h == t)", h, t);
    s->time = t;
    /* Integrate to each event in turn: sample ticks (the integrator stops there) and state
     * events (the integrator stops just past the crossing); the event iteration, and on. A
     * tick at t + h is handled in this step: the outputs at a communication point are the
     * values after an event there (as Model Exchange importers report them). */
    for (long events = 0;; ++events) {
        double tick, target = t_end;
        int x_changed = 0;
        if (events > CORE_MAX_STEPS) {
            s->mode = MODE_ERROR;
            return FAIL(core, CORE_ERROR, "more than %d events in the step from t = %.17g: the "
                        "model chatters at t = %.17g", CORE_MAX_STEPS, t, s->time);
        }
        int timed = core_next_event_time(core, &tick) && tick <= t_end + 1e-12 * fmax(1.0, fabs(t_end));
        if (timed) target = fmin(t_end, fmax(tick, s->time));
        status = integrate(core, target);
        core->cache_valid = 0;
        if (status == CORE_OK && !timed) break;
        if (status != CORE_OK && status != CORE_EVENT) break;
        if (status == CORE_OK) s->time = target;
        if (core_event_iteration(core, 0, 1, &x_changed) != CORE_OK) {
            status = CORE_ERROR;
            break;
        }
        status = CORE_OK;
        if (s->time >= t_end) break;
    }
    if (status == CORE_OK) s->time = t_end;
    if (status == CORE_ERROR) s->mode = MODE_ERROR;
    if (status != CORE_ERROR) s->last_successful_time = s->time;
    return status;
}

/* ------------------------------------------------------------------------- Model Exchange */

CoreStatus core_enter_event_mode(Core* core) {
    core->s.mode = MODE_EVENT;
    return CORE_OK;
}

CoreStatus core_enter_continuous_time_mode(Core* core) {
    core->s.mode = MODE_CONTINUOUS;
    return CORE_OK;
}

CoreStatus core_set_time(Core* core, double t) {
    if (!isfinite(t)) return FAIL(core, CORE_ERROR, "set time: %g is not finite", t);
    core->s.time = t;
    core->s.last_successful_time = t;
    core->cache_valid = 0;
    return CORE_OK;
}

static CoreStatus check_count(Core* core, size_t n, size_t expected, const char* what) {
    if (n == expected) return CORE_OK;
    return FAIL(core, CORE_ERROR, "%s: %u values given, the model has %u", what, (unsigned)n,
                (unsigned)expected);
}

CoreStatus core_set_continuous_states(Core* core, const double x[], size_t n) {
    if (check_count(core, n, MODEL_NX, "set continuous states") != CORE_OK) return CORE_ERROR;
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(x[i]))
            return FAIL(core, CORE_ERROR, "set continuous states: state %u is %g at t = %.17g",
                        (unsigned)i, x[i], core->s.time);
    memcpy(core->s.x, x, n * sizeof(double));
    core->cache_valid = 0;
    return CORE_OK;
}

CoreStatus core_get_continuous_states(Core* core, double x[], size_t n) {
    if (check_count(core, n, MODEL_NX, "get continuous states") != CORE_OK) return CORE_ERROR;
    memcpy(x, core->s.x, n * sizeof(double));
    return CORE_OK;
}

CoreStatus core_get_derivatives(Core* core, double dx[], size_t n) {
    if (check_count(core, n, MODEL_NX, "get derivatives") != CORE_OK) return CORE_ERROR;
    if (refresh(core, CACHE_XDOT) != CORE_OK) return CORE_ERROR;
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(core->xdot[i]))
            return FAIL(core, CORE_ERROR, "the derivative of state %u is %g at t = %.17g",
                        (unsigned)i, core->xdot[i], core->s.time);
    memcpy(dx, core->xdot, n * sizeof(double));
    return CORE_OK;
}

CoreStatus core_get_nominals(Core* core, double nominals[], size_t n) {
    if (check_count(core, n, MODEL_NX, "get nominals") != CORE_OK) return CORE_ERROR;
    for (size_t i = 0; i < n; ++i) nominals[i] = 1.0;
    return CORE_OK;
}

/* Model Exchange's indicators carry a hysteresis: relation k's is shifted by a small
 * fraction of its scale away from its current value, so that where the importer finds it
 * zero, the relation has changed (unshifted, an importer stopping exactly on a crossing,
 * a - b = 0, would see no change and miss the event for good). */
#define HYSTERESIS 1e-9

CoreStatus core_get_event_indicators(Core* core, double z[], size_t n) {
    if (check_count(core, n, MODEL_NR, "get event indicators") != CORE_OK) return CORE_ERROR;
    if (refresh(core, CACHE_IND) != CORE_OK) return CORE_ERROR;
    for (size_t k = 0; k < n; ++k) {
        int greater = model_relation_ops[k] >= 2; /* > or >= */
        int holds = core->s.d[model_relation_flags[k]] != 0.0;
        double shift = HYSTERESIS * core->ind[MODEL_NR + k];
        z[k] = core->ind[k] + (holds == greater ? shift : -shift);
    }
    return CORE_OK;
}

CoreStatus core_directional_derivative(Core* core, const unsigned int unknowns[], size_t n_unknown,
                                       const unsigned int knowns[], size_t n_known,
                                       const double seed[], double sensitivity[]) {
    CoreState* s = &core->s;
    double dx[MODEL_NX + 1] = {0}, du[MODEL_NU + 1] = {0}, dxdot[MODEL_NX + 1], dy[MODEL_NY + 1];
    for (size_t k = 0; k < n_unknown; ++k) {
        const VarInfo* v = lookup(core, unknowns[k], "directional derivative");
        if (!v) return CORE_ERROR;
        if (v->kind != VAR_DERIVATIVE && v->kind != VAR_OUTPUT && v->kind != VAR_STATE)
            return FAIL(core, CORE_ERROR, "directional derivative: unknown %s is not a derivative "
                        "or an output", v->name);
    }
    for (size_t k = 0; k < n_known; ++k) {
        const VarInfo* v = lookup(core, knowns[k], "directional derivative");
        if (!v) return CORE_ERROR;
        if (v->kind == VAR_STATE) dx[v->index] += seed[k];
        else if (v->kind == VAR_INPUT) du[v->index] += seed[k];
        else return FAIL(core, CORE_ERROR, "directional derivative: known %s is not a state or "
                         "an input", v->name);
    }
    if (model_directional(s->time, s->x, s->u, s->p, s->d, dx, du, dxdot, dy, core->w, core->iw) != 0)
        return FAIL(core, CORE_ERROR, "directional derivatives could not be evaluated at t = %.17g",
                    s->time);
    for (size_t k = 0; k < n_unknown; ++k) {
        const VarInfo* v = &model_variables[unknowns[k]];
        /* A state as unknown is an output that is a state: its derivative is its seed. */
        sensitivity[k] = v->kind == VAR_DERIVATIVE ? dxdot[v->index]
                       : v->kind == VAR_OUTPUT ? dy[v->index] : dx[v->index];
    }
    return CORE_OK;
}

/* ------------------------------------------------------------------------------ FMU state */

CoreStatus core_get_state(Core* core, void** state) {
    if (!*state) *state = malloc(sizeof(CoreState));
    if (!*state) return FAIL(core, CORE_ERROR, "get FMU state: out of memory");
    memcpy(*state, &core->s, sizeof(CoreState));
    return CORE_OK;
}

CoreStatus core_set_state(Core* core, const void* state) {
    if (!state) return FAIL(core, CORE_ERROR, "set FMU state: no state given");
    memcpy(&core->s, state, sizeof(CoreState));
    core->cache_valid = 0;
    return CORE_OK;
}

void core_free_state(void* state) { free(state); }

size_t core_serialized_size(void) { return sizeof(SerialHeader) + sizeof(CoreState); }

CoreStatus core_serialize(Core* core, const void* state, unsigned char bytes[], size_t size) {
    SerialHeader header;
    if (!state) return FAIL(core, CORE_ERROR, "serialize FMU state: no state given");
    if (size < core_serialized_size())
        return FAIL(core, CORE_ERROR, "serialize FMU state: buffer of %u bytes is too small",
                    (unsigned)size);
    memset(&header, 0, sizeof(header));
    header.magic = SERIAL_MAGIC;
    header.size = (unsigned int)sizeof(CoreState);
    strncpy(header.token, MODEL_INSTANTIATION_TOKEN, sizeof(header.token) - 1);
    memcpy(bytes, &header, sizeof(header));
    memcpy(bytes + sizeof(header), state, sizeof(CoreState));
    return CORE_OK;
}

/* The first field of a state that no instance of this FMU could have saved, or NULL. */
static const char* invalid_field(const CoreState* s) {
    if (!isfinite(s->time)) return "time";
    if (!isfinite(s->last_successful_time)) return "last successful time";
    for (int i = 0; i < MODEL_NX; ++i) {
        if (!isfinite(s->x[i])) return "state value";
        if (s->x_set[i] != 0 && s->x_set[i] != 1) return "start-value flag";
    }
    for (int i = 0; i < MODEL_NU; ++i)
        if (!isfinite(s->u[i])) return "input value";
    for (int i = 0; i < MODEL_NP; ++i)
        if (!isfinite(s->p[i])) return "parameter value";
    for (int i = 0; i < MODEL_ND; ++i)
        if (!isfinite(s->d[i])) return "discrete value";
    for (int i = 0; i < MODEL_NS; ++i)
        if (!isfinite(s->next_sample[i]) || !isfinite(s->sample_interval[i]) ||
            !isfinite(s->sample_start[i]) || !(s->sample_count[i] >= 0.0)) return "sample time";
    if (s->solver != SOLVER_DOPRI5 && s->solver != SOLVER_RK4) return "solver";
    if (s->substeps < 1 || s->substeps > CORE_MAX_STEPS) return "RK4 sub-step count";
    if (!(s->tolerance > 0.0) || !isfinite(s->tolerance)) return "tolerance";
    if (!(s->h >= 0.0) || !isfinite(s->h)) return "step size";
    if (s->mode != MODE_INSTANTIATED && s->mode != MODE_INITIALIZATION && s->mode != MODE_STEP &&
        s->mode != MODE_TERMINATED && s->mode != MODE_EVENT && s->mode != MODE_CONTINUOUS)
        return "mode";
    return NULL;
}

CoreStatus core_deserialize(Core* core, const unsigned char bytes[], size_t size, void** state) {
    SerialHeader header;
    if (size != core_serialized_size())
        return FAIL(core, CORE_ERROR, "deserialize FMU state: %u bytes, expected %u",
                    (unsigned)size, (unsigned)core_serialized_size());
    memcpy(&header, bytes, sizeof(header));
    if (header.magic != SERIAL_MAGIC || header.size != sizeof(CoreState) ||
        strncmp(header.token, MODEL_INSTANTIATION_TOKEN, sizeof(header.token) - 1) != 0)
        return FAIL(core, CORE_ERROR, "deserialize FMU state: the bytes are not a state of this FMU");
    CoreState candidate;
    memcpy(&candidate, bytes + sizeof(header), sizeof(CoreState));
    const char* bad = invalid_field(&candidate);
    if (bad)
        return FAIL(core, CORE_ERROR, "deserialize FMU state: the bytes carry an invalid %s", bad);
    if (!*state) *state = malloc(sizeof(CoreState));
    if (!*state) return FAIL(core, CORE_ERROR, "deserialize FMU state: out of memory");
    memcpy(*state, &candidate, sizeof(CoreState));
    return CORE_OK;
}
