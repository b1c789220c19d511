/* Many Co-Simulation FMU instances set, stepped and read in one call (cosim/fmi_batch.py).
 *
 * Each plant's FMI functions are called through the pointers its own FMU library exports,
 * with its own value references and buffers, in the order given: exactly the calls the
 * Python plant adapter makes one at a time. The loop stops at the first call that returns
 * discard or worse (or, FMI 3, a step that asks to terminate, or an output that is NaN or
 * Inf) and says which plant and which call; the adapter then raises its own error. */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {
    void *instance;
    int version;                /* FMI 2 or 3 */
    int write;                  /* set the inputs before stepping (batch_step) */
    void *get, *set, *step;     /* fmi2GetReal, fmi2SetReal, fmi2DoStep or the Float64 ones */
    const uint32_t *in_refs, *out_refs;
    size_t n_in, n_out;         /* value references */
    size_t v_in, v_out;         /* values (an FMI 3 array variable has several) */
    const double *in_values;
    double *out_values;
    bool *event, *terminate, *early;  /* FMI 3 step: event handling needed, terminate, early return */
    double *last_time;                /* FMI 3 step: last successful time */
} Plant;

enum Call { SET = 0, STEP = 1, GET = 2, NOT_FINITE = 3 };

typedef int (*Set2)(void *, const uint32_t *, size_t, const double *);
typedef int (*Get2)(void *, const uint32_t *, size_t, double *);
typedef int (*Step2)(void *, double, double, int);
typedef int (*Set3)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*Get3)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*Step3)(void *, double, double, bool, bool *, bool *, bool *, double *);

static int set_inputs(const Plant *p) {
    if (p->n_in == 0) return 0;
    if (p->version == 2) return ((Set2)p->set)(p->instance, p->in_refs, p->n_in, p->in_values);
    return ((Set3)p->set)(p->instance, p->in_refs, p->n_in, p->in_values, p->v_in);
}

static int get_outputs(const Plant *p) {
    if (p->n_out == 0) return 0;
    if (p->version == 2) return ((Get2)p->get)(p->instance, p->out_refs, p->n_out, p->out_values);
    return ((Get3)p->get)(p->instance, p->out_refs, p->n_out, p->out_values, p->v_out);
}

static long failed(long i, int call, int status, int *what, int *result) {
    *what = call;
    *result = status;
    return i;
}

/* Set the inputs (where write) and step each plant from t by h; -1, or the failing plant. */
long batch_step(long n, const Plant *plants, double t, double h, int *what, int *status) {
    for (long i = 0; i < n; i++) {
        const Plant *p = &plants[i];
        int s = p->write ? set_inputs(p) : 0;
        if (s > 1) return failed(i, SET, s, what, status);
        if (p->version == 2) {
            s = ((Step2)p->step)(p->instance, t, h, 1);
        } else {
            s = ((Step3)p->step)(p->instance, t, h, true, p->event, p->terminate, p->early, p->last_time);
        }
        if (s > 1 || (p->version == 3 && *p->terminate)) return failed(i, STEP, s, what, status);
    }
    return -1;
}

/* Set the inputs (if write) and get the outputs of each plant, checking they are finite;
 * -1, or the failing plant. */
long batch_read(long n, const Plant *plants, int write, int *what, int *status) {
    for (long i = 0; i < n; i++) {
        const Plant *p = &plants[i];
        int s = write ? set_inputs(p) : 0;
        if (s > 1) return failed(i, SET, s, what, status);
        s = get_outputs(p);
        if (s > 1) return failed(i, GET, s, what, status);
        for (size_t k = 0; k < p->v_out; k++) {
            if (!isfinite(p->out_values[k])) return failed(i, NOT_FINITE, s, what, status);
        }
    }
    return -1;
}
