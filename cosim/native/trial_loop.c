/* A master's trial in one native loop (cosim/native_loop.py), compiled after fmi_batch.c.
 *
 * The same steps as Master.run_trial's Python loop, in the same order, on the same buffers:
 * at each communication point the actions in evaluation order (a plant's outputs read, a
 * block's compiled kernel called at its samples), the blocks' float outputs checked finite,
 * the recorded signals copied, then the connections carried to the plants and every plant
 * stepped. Whatever the loop does not do itself it hands back to Python, saying where it
 * stopped: a block without a kernel (or whose kernel asks for it), a failing FMI call, a
 * value that is not finite. Python does that part and resumes the loop where it stopped. */

typedef struct {
    double *destination;
    const double *source;
    long size;
    int scaled;                 /* destination = factor * source + offset */
    double factor, offset;
} Copy;

typedef int64_t (*Kernel)(double t, int64_t k, double **ports, int64_t *sizes);

enum Kind { READ = 0, KERNEL = 1, PYTHON = 2 };

typedef struct {
    int kind;
    long ratio;                 /* runs at the steps k with k % ratio == 0 */
    const Copy *copies;         /* carried before the action */
    long n_copies;
    const Plant *plant;         /* READ: one plant, its inputs set first if write */
    int write;
    int *what, *status;         /* READ: the failing call, as batch_read says */
    Kernel kernel;              /* KERNEL */
    double **ports;
    int64_t *sizes;
} Action;

typedef struct {
    char *destination;          /* row k at destination + k * bytes */
    const char *source;
    long bytes;
} Record;

typedef struct {
    long n_actions;
    const Action *actions;
    const double *times;        /* times[0..steps] */
    long steps;
    double h;
    const double *floats;       /* every block's float outputs, checked finite at each point */
    long n_floats;
    long n_records;
    const Record *records;
    const Copy *copies;         /* carried before the plants step */
    long n_copies;
    long n_plants;
    const Plant *plants;
    int *what, *status;         /* the failing step, as batch_step says */
    long failed;                /* the plant of the batch whose step failed */
} Loop;

enum Stop { STOP_DONE = 0, STOP_PYTHON = 1, STOP_READ_FAILED = 2, STOP_NOT_FINITE = 3, STOP_STEP_FAILED = 4 };

static void carry(const Copy *copies, long n) {
    for (long c = 0; c < n; c++) {
        const Copy *x = &copies[c];
        if (x->scaled) {
            for (long i = 0; i < x->size; i++) x->destination[i] = x->source[i] * x->factor + x->offset;
        } else {
            memcpy(x->destination, x->source, (size_t)x->size * sizeof(double));
        }
    }
}

static bool finite_sum(const double *values, long n) {
    double sum = 0.0;
    for (long i = 0; i < n; i++) sum += values[i];
    return isfinite(sum);
}

/* Run from action *action of point *k up to (not including) point stop; *k and *action say
 * where it stopped. *action == n_actions: the finite check; n_actions + 1: recording and
 * stepping. */
long loop_run(Loop *L, long *k, long *action, long stop) {
    for (; *k < stop; (*k)++, *action = 0) {
        double t = L->times[*k];
        for (; *action < L->n_actions; (*action)++) {
            const Action *a = &L->actions[*action];
            if (*k % a->ratio) continue;
            if (a->kind == PYTHON) return STOP_PYTHON;
            if (a->kind == READ) {
                if (a->write && !finite_sum(L->floats, L->n_floats)) return STOP_NOT_FINITE;
                carry(a->copies, a->n_copies);
                if (batch_read(1, a->plant, a->write, a->what, a->status) >= 0) return STOP_READ_FAILED;
            } else {
                carry(a->copies, a->n_copies);
                if (a->kernel(t, *k, a->ports, a->sizes)) return STOP_PYTHON;
            }
        }
        if (*action == L->n_actions) {
            if (!finite_sum(L->floats, L->n_floats)) return STOP_NOT_FINITE;
            (*action)++;
        }
        for (long r = 0; r < L->n_records; r++) {
            const Record *x = &L->records[r];
            memcpy(x->destination + *k * x->bytes, x->source, (size_t)x->bytes);
        }
        if (*k < L->steps) {
            carry(L->copies, L->n_copies);
            L->failed = batch_step(L->n_plants, L->plants, t, L->h, L->what, L->status);
            if (L->failed >= 0) return STOP_STEP_FAILED;
        }
    }
    return STOP_DONE;
}
