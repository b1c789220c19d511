/* rehab-cosim FMU core: what every exported model shares, independent of the FMI version.
 *
 * The model-specific part is generated (model_config.h: sizes and names; model.c: the
 * variable table, default values and wrappers around the CasADi-generated functions).
 * fmi2Functions.c and fmi3Functions.c translate the FMI calls into the calls below.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>
#include "model_config.h"

/* Numeric values equal to fmi2Status and fmi3Status; CORE_EVENT (never returned to an
 * importer) is the integrator stopping at a state event. */
typedef enum { CORE_OK = 0, CORE_WARNING = 1, CORE_DISCARD = 2, CORE_ERROR = 3, CORE_FATAL = 4,
               CORE_EVENT = 100 } CoreStatus;

typedef enum {
    VAR_TIME, VAR_STATE, VAR_DERIVATIVE, VAR_INPUT, VAR_OUTPUT, VAR_PARAMETER,
    VAR_CALCULATED, VAR_LOCAL, VAR_SOLVER, VAR_SUBSTEPS, VAR_DISCRETE, VAR_INDICATOR
} VarKind;

typedef struct {
    VarKind kind;
    int index;   /* into x, u, y, p, c, z, d or the event indicators */
    int tunable; /* parameters: may change in step mode */
    const char* name;
} VarInfo;

/* ---- generated in model.c ---- */
extern const VarInfo model_variables[MODEL_NVARS];
extern const double model_parameter_defaults[MODEL_NP + 1];
extern const double model_input_starts[MODEL_NU + 1];
/* Per event indicator: its relation (0 <, 1 <=, 2 >, 3 >=, of indicator and 0) and the
 * index of its relation flag among the discrete variables d. */
extern const int model_relation_ops[MODEL_NR + 1];
extern const int model_relation_flags[MODEL_NR + 1];
/* Returned by model_derivatives, model_outputs and model_locals when a nonlinear algebraic
 * loop's Newton iteration did not converge. */
#define MODEL_LOOP_FAILED 2
/* Returned by model_initial_states when Newton's method did not solve the initial equations. */
#define MODEL_INIT_FAILED 3
/* The message of a failed model function's return code. */
const char* core_failure(int rc);
/* Each returns 0 on success; w and iw are work arrays of MODEL_SZ_W and MODEL_SZ_IW.
 * d are the discrete variables (constant between events; none for a continuous model). */
int model_derivatives(double t, const double* x, const double* u, const double* p, const double* d,
                      double* xdot, double* w, long long* iw);
int model_outputs(double t, const double* x, const double* u, const double* p, const double* d,
                  double* y, double* w, long long* iw);
int model_locals(double t, const double* x, const double* u, const double* p, const double* d,
                 double* z, double* w, long long* iw);
int model_start_states(const double* p, double* x0, double* w, long long* iw);
int model_start_discrete(const double* p, double* d0, double* w, long long* iw);
/* The states that satisfy the initial equations (Newton's method from x, whose fixed states
 * it keeps); x0 = x when the model has none. */
int model_initial_states(double t, const double* x, const double* u, const double* p, double* x0,
                         double* w, long long* iw);
int model_calculated_parameters(const double* p, double* c, double* w, long long* iw);
/* Forward directional derivatives (CasADi AD): dxdot = df/dx dx + df/du du, dy likewise. */
int model_directional(double t, const double* x, const double* u, const double* p, const double* d,
                      const double* dx, const double* du, double* dxdot, double* dy,
                      double* w, long long* iw);
/* Event indicators (a - b of each relation, then their scales 1 + |a| + |b|), and one step
 * of the event iteration: (x, d) -> (x_next, d_next) with
 * samples[k] = 1 where sample k ticks now and initial = 1 at the end of initialisation. */
int model_indicators(double t, const double* x, const double* u, const double* p, const double* d,
                     double* ind, double* w, long long* iw);
int model_update(double t, const double* x, const double* u, const double* p, const double* d,
                 const double* samples, double initial, double* x_next, double* d_next,
                 double* w, long long* iw);
/* Each assertion's condition (hold[k] = 0: assertion k fails) and its message. */
extern const char* const model_assertion_messages[MODEL_NA + 1];
int model_assertions(double t, const double* x, const double* u, const double* p, const double* d,
                     double* hold, double* w, long long* iw);
/* Start and interval of each sample(start, interval). */
int model_samples(const double* p, double* start, double* interval, double* w, long long* iw);

/* ---- the instance ---- */
/* MODE_STEP is Co-Simulation's step mode; MODE_EVENT and MODE_CONTINUOUS are Model
 * Exchange's Event Mode and Continuous-Time Mode. */
typedef enum {
    MODE_INSTANTIATED = 1, MODE_INITIALIZATION = 2, MODE_STEP = 4, MODE_TERMINATED = 8,
    MODE_ERROR = 16, MODE_EVENT = 32, MODE_CONTINUOUS = 64
} Mode;

#define MODES_RUNNING (MODE_STEP | MODE_EVENT | MODE_CONTINUOUS)
#define MODES_ALL (MODE_INSTANTIATED | MODE_INITIALIZATION | MODES_RUNNING | MODE_TERMINATED | MODE_ERROR)
/* Where Model Exchange's getters (states, derivatives, event indicators) may be called. */
#define MODES_ME_READABLE (MODE_INITIALIZATION | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED | MODE_ERROR)

enum { SOLVER_DOPRI5 = 1, SOLVER_RK4 = 2 };

/* Work limit of one communication step: Dormand-Prince steps, or RK4 sub-steps. */
#define CORE_MAX_STEPS 1000000

/* Everything that get/set FMU state saves: plain data, so it is copied with memcpy. */
typedef struct {
    double time;
    double x[MODEL_NX + 1];
    double u[MODEL_NU + 1];
    double p[MODEL_NP + 1];
    int x_set[MODEL_NX + 1]; /* state given explicitly before initialisation */
    int solver;
    int substeps;
    double tolerance;
    double h;                /* Dormand-Prince step size carried between communication steps */
    double d[MODEL_ND + 1];  /* discrete variables */
    double next_sample[MODEL_NS + 1];     /* the next tick of each sample(): */
    double sample_start[MODEL_NS + 1];    /* start + count * interval */
    double sample_interval[MODEL_NS + 1];
    double sample_count[MODEL_NS + 1];
    double last_successful_time;
    Mode mode;
} CoreState;

typedef void (*CoreLogger)(void* env, CoreStatus status, const char* category, const char* message);

typedef struct {
    CoreState s;
    int model_exchange; /* instantiated for Model Exchange (else Co-Simulation) */
    char* name;
    int logging_on;
    CoreLogger logger;
    void* logger_env;
    int cache_valid; /* bit mask of CACHE_* */
    int failure;     /* return code of the last failed model function */
    double xdot[MODEL_NX + 1];
    double y[MODEL_NY + 1];
    double z[MODEL_NZ + 1];
    double c[MODEL_NC + 1];
    double k[7][MODEL_NX + 1]; /* integrator stages */
    double dense[5][MODEL_NX + 1]; /* dense output of the last step (event location) */
    double ind[2 * MODEL_NR + 1]; /* indicators, then their scales */
    double d_next[MODEL_ND + 1];
    double hold[MODEL_NA + 1];
    double xs[MODEL_NX + 1];
    double xn[MODEL_NX + 1];
    double w[MODEL_SZ_W + 1];
    long long iw[MODEL_SZ_IW + 1];
} Core;

Core* core_new(const char* name, CoreLogger logger, void* logger_env, int logging_on,
               int model_exchange);
void core_free(Core* core);
void core_reset(Core* core);
void core_log(Core* core, CoreStatus status, const char* category, const char* fmt, ...);

/* Returns CORE_OK when the instance is in one of the modes (a bit mask), else logs. */
CoreStatus core_check_mode(Core* core, int modes, const char* function);

CoreStatus core_setup(Core* core, int tolerance_defined, double tolerance, double start_time);
CoreStatus core_enter_initialization(Core* core);
CoreStatus core_exit_initialization(Core* core);
CoreStatus core_terminate(Core* core);

CoreStatus core_get_real(Core* core, const unsigned int vr[], size_t n, double value[]);
CoreStatus core_set_real(Core* core, const unsigned int vr[], size_t n, const double value[]);
CoreStatus core_get_integer(Core* core, const unsigned int vr[], size_t n, int value[]);
CoreStatus core_set_integer(Core* core, const unsigned int vr[], size_t n, const int value[]);
/* A type the model has no variables of: only n == 0 is valid. */
CoreStatus core_no_variables(Core* core, size_t n, const char* type);

CoreStatus core_do_step(Core* core, double t, double h);

/* ---- events ---- */
/* The event iteration at the current time, to a fixed point; samples tick if ticks is set.
 * Sets *x_changed when a state was reinitialised. */
CoreStatus core_event_iteration(Core* core, int initial, int ticks, int* x_changed);
/* The next sample tick after the current time, if the model has a sample(). */
int core_next_event_time(Core* core, double* t);
/* 1 if a relation's value at (t, x) differs from its flag (an event), 0 if not, -1 if the
 * indicators cannot be evaluated. */
int core_crossed(Core* core, double t, const double* x);

/* CORE_ERROR, with the message of the first assertion that fails at (t, x), else CORE_OK. */
CoreStatus core_check_assertions(Core* core, double t, const double* x);

/* ---- Model Exchange ---- */
CoreStatus core_enter_event_mode(Core* core);
CoreStatus core_enter_continuous_time_mode(Core* core);
CoreStatus core_set_time(Core* core, double t);
CoreStatus core_set_continuous_states(Core* core, const double x[], size_t n);
CoreStatus core_get_continuous_states(Core* core, double x[], size_t n);
CoreStatus core_get_derivatives(Core* core, double dx[], size_t n);
CoreStatus core_get_nominals(Core* core, double nominals[], size_t n);
CoreStatus core_get_event_indicators(Core* core, double z[], size_t n);

/* Directional derivatives of derivatives and outputs (unknowns) with respect to states and
 * inputs (knowns), at the current time, states and inputs. */
CoreStatus core_directional_derivative(Core* core, const unsigned int unknowns[], size_t n_unknown,
                                       const unsigned int knowns[], size_t n_known,
                                       const double seed[], double sensitivity[]);

CoreStatus core_get_state(Core* core, void** state);
CoreStatus core_set_state(Core* core, const void* state);
void core_free_state(void* state);
size_t core_serialized_size(void);
CoreStatus core_serialize(Core* core, const void* state, unsigned char bytes[], size_t size);
CoreStatus core_deserialize(Core* core, const unsigned char bytes[], size_t size, void** state);

/* ---- integrators (integrators.c) ---- */
/* Advance s->x from s->time to t_end. On CORE_EVENT it stopped at a state event, at the
 * first point past the crossing (s->time < t_end); on CORE_DISCARD the state holds the last
 * accepted point (s->time < t_end); on CORE_ERROR it is not meaningful (the instance enters
 * its error state). */
CoreStatus integrate(Core* core, double t_end);

#endif
