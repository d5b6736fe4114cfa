/* The physics-rate work of gantry_sim.rig.physics.GantryPhysics in C: the same operations, in
 * the same order, as its Python reference (GantryPhysics._step_python), so that both give the
 * same bits.
 *
 * A Stepper runs n physics steps in one call (step), or a frequency-response test's open-loop
 * sequence (open_loop: a row of drive inputs per step, the sensors read before each step and
 * recomputed after it with MuJoCo's mj_kinematics, mj_tendon and mj_sensorPos). Before each step it sets the rig's physics-rate
 * forces (the force ripple into qfrc_applied, the Stribeck level into dof_frictionloss); it
 * calls MuJoCo's own mj_step; after each step it does the servo drives' work: the force
 * statistics, the force-limit flags, the anti-windup clamp of the integral actuator's
 * activation and the I^2 t fold-back (the drive tendon's force range).
 *
 * No MuJoCo header is needed and no MuJoCo struct is read: the Stepper is given mj_step's
 * address, taken from the libmujoco instance the Python bindings loaded (gantry_sim.rig.native
 * checks its version), the mjModel and mjData addresses as opaque pointers, and the addresses
 * of the float64 arrays it reads and writes (views into mjModel and mjData that the bindings
 * expose). The Python objects those belong to are kept alive by the Stepper.
 *
 * Every index configure() is given is checked against the sizes of the arrays it indexes. A
 * MuJoCo error inside mj_step (mju_error, which would otherwise end the process) is caught by a
 * thread-local log handler installed for the call (MuJoCo's _mjPRIVATE_setTlsLogHandler, as its
 * own bindings do) and raised as MuJoCoError; the handler reads only the message's level and
 * subject (the first int and the char[1024] after the second of mjLogMessage) and passes every
 * other message on to the handler that was active. A Stepper that is stepping (the GIL is
 * released around the steps) refuses to be configured, re-initialized or stepped again.
 *
 * Built with -ffp-contract=off and without fast math (pyproject.toml): one IEEE operation per
 * Python float operation, as in the Python reference.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <setjmp.h>
#include <string.h>

#if defined(__FAST_MATH__)
#error "the physics stepper must be built without fast math (it must give the Python reference's bits)"
#endif
#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0
#include <float.h>
#if FLT_EVAL_METHOD != 0
#error "the physics stepper needs double arithmetic without excess precision"
#endif
#endif

typedef void (*mj_step_fn)(const void *m, void *d);
typedef void (*log_fn)(const void *message);        /* mjfLogHandler */
typedef log_fn (*set_log_fn)(log_fn handler);       /* _mjPRIVATE_setTlsLogHandler */
typedef log_fn (*get_log_fn)(void);                 /* _mjPRIVATE_getGlobalLogHandler */

#define LOG_ERROR 3      /* mjLOG_ERROR */
#define SUBJECT_AT 8     /* offsetof(mjLogMessage, subject): after two ints */
#define SUBJECT_SIZE 1024

static PyObject *MuJoCoError;

/* The thread's active catch: where an error in mj_step jumps to, its message, and the handler
 * that was active before (every other message goes on to it, or to the global one). */
static _Thread_local jmp_buf *tl_jump;
static _Thread_local char tl_message[SUBJECT_SIZE];
static _Thread_local log_fn tl_previous;
static _Thread_local log_fn tl_global;

static void on_log(const void *message) {
    if (*(const int *)message == LOG_ERROR && tl_jump != NULL) {
        strncpy(tl_message, (const char *)message + SUBJECT_AT, SUBJECT_SIZE - 1);
        tl_message[SUBJECT_SIZE - 1] = '\0';
        longjmp(*tl_jump, 1);
    }
    log_fn next = tl_previous != NULL ? tl_previous : tl_global;
    if (next != NULL) next(message);
}

#define MAX_RATE 8
#define MAX_DRIVES 8
#define MAX_JOINTS 8
/* Per drive, the state columns (GantryPhysics.DRIVE_STATE). */
enum { S_HEAT, S_FOLDED, S_N, S_F2, S_PEAK, S_AT, S_USE, S_FLAG, S_COLUMNS };

typedef struct {
    Py_ssize_t qadr, dof;
    double ripple, wavenumber, coulomb, stribeck, inverse_vs;
} RateItem;

typedef struct {
    Py_ssize_t p, i, tendon, actadr, njoints;
    Py_ssize_t qadr[MAX_JOINTS];
    double coef[MAX_JOINTS];
    double gain, bias;
    double capacity, fc2, peak, continuous, release;
} Drive;

/* The sizes of the arrays the Stepper indexes. */
enum { Z_QPOS, Z_QVEL, Z_FORCE, Z_TENDON, Z_ACT, Z_STATE_ROWS, Z_COUNT };

typedef struct {
    PyObject_HEAD
    mj_step_fn step;
    set_log_fn set_log;
    get_log_fn get_log;
    void *m, *d;
    double *qpos, *qvel, *qfrc, *loss, *force, *frcrange, *act, *state;
    Py_ssize_t size[Z_COUNT];
    int busy;
    Py_ssize_t nrate, ndrive;
    RateItem rate[MAX_RATE];
    Drive drive[MAX_DRIVES];
    int limited;
    /* open_loop's read-out after each step (mj_kinematics, mj_tendon, mj_sensorPos), the
     * drive inputs it sets and the sensor readings it takes (set_open_loop; NULL: none) */
    mj_step_fn readout[3];
    double *ctrl, *sensordata;
    Py_ssize_t nu, nsensor;
    PyObject *keep; /* the objects whose memory the pointers are into */
} Stepper;

static void *address(PyObject *o, const char *what) {
    if (!PyLong_CheckExact(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be an address (int); got %R", what, o);
        return NULL;
    }
    void *p = PyLong_AsVoidPtr(o);
    if (p == NULL && !PyErr_Occurred())
        PyErr_Format(PyExc_ValueError, "%s is a null address", what);
    return p;
}

static int number(PyObject *seq, Py_ssize_t k, double *out) {
    PyObject *o = PySequence_Fast_GET_ITEM(seq, k);
    if (!PyFloat_CheckExact(o)) {
        PyErr_Format(PyExc_TypeError, "item %zd must be a float; got %R", k, o);
        return -1;
    }
    *out = PyFloat_AS_DOUBLE(o);
    return 0;
}

static int index_of(PyObject *seq, Py_ssize_t k, Py_ssize_t *out) {
    PyObject *o = PySequence_Fast_GET_ITEM(seq, k);
    if (!PyLong_CheckExact(o)) {
        PyErr_Format(PyExc_TypeError, "item %zd must be an int; got %R", k, o);
        return -1;
    }
    Py_ssize_t v = PyLong_AsSsize_t(o);
    if (v == -1 && PyErr_Occurred()) return -1;
    if (v < 0) {
        PyErr_Format(PyExc_ValueError, "item %zd must be an index >= 0; got %zd", k, v);
        return -1;
    }
    *out = v;
    return 0;
}

/* configure(rate, drives, limited): rate a sequence of (qadr, dof, ripple, wavenumber,
 * coulomb, stribeck, inverse_vs); drives a sequence of (p, i, tendon, actadr, gain, bias,
 * capacity, fc2, peak, continuous, release, qadr0, coef0, qadr1, coef1, ...). */
static PyObject *Stepper_configure(Stepper *self, PyObject *args) {
    PyObject *rate, *drives;
    int limited;
    if (!PyArg_ParseTuple(args, "OOp", &rate, &drives, &limited)) return NULL;
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "the Stepper is stepping: configure it between steps");
        return NULL;
    }
    PyObject *r = PySequence_Fast(rate, "rate must be a sequence");
    if (!r) return NULL;
    PyObject *dr = PySequence_Fast(drives, "drives must be a sequence");
    if (!dr) { Py_DECREF(r); return NULL; }
    RateItem items[MAX_RATE];
    Drive ds[MAX_DRIVES];
    Py_ssize_t nr = PySequence_Fast_GET_SIZE(r), nd = PySequence_Fast_GET_SIZE(dr);
    if (nr > MAX_RATE || nd > MAX_DRIVES) {
        PyErr_Format(PyExc_ValueError, "at most %d rate items and %d drives; got %zd and %zd",
                     MAX_RATE, MAX_DRIVES, nr, nd);
        goto fail;
    }
    for (Py_ssize_t k = 0; k < nr; k++) {
        PyObject *t = PySequence_Fast(PySequence_Fast_GET_ITEM(r, k), "a rate item must be a sequence");
        if (!t) goto fail;
        RateItem *it = &items[k];
        int bad = PySequence_Fast_GET_SIZE(t) != 7;
        if (bad) PyErr_SetString(PyExc_ValueError, "a rate item has 7 entries");
        bad = bad || index_of(t, 0, &it->qadr) || index_of(t, 1, &it->dof) ||
              number(t, 2, &it->ripple) || number(t, 3, &it->wavenumber) ||
              number(t, 4, &it->coulomb) || number(t, 5, &it->stribeck) ||
              number(t, 6, &it->inverse_vs);
        Py_DECREF(t);
        if (bad) goto fail;
    }
    for (Py_ssize_t k = 0; k < nd; k++) {
        PyObject *t = PySequence_Fast(PySequence_Fast_GET_ITEM(dr, k), "a drive must be a sequence");
        if (!t) goto fail;
        Drive *d = &ds[k];
        Py_ssize_t size = PySequence_Fast_GET_SIZE(t);
        int bad = size < 11 || (size - 11) % 2 || (size - 11) / 2 > MAX_JOINTS;
        if (bad) PyErr_SetString(PyExc_ValueError, "a drive has 11 entries and its joints' pairs");
        bad = bad || index_of(t, 0, &d->p) || index_of(t, 1, &d->i) ||
              index_of(t, 2, &d->tendon) || index_of(t, 3, &d->actadr) ||
              number(t, 4, &d->gain) || number(t, 5, &d->bias) || number(t, 6, &d->capacity) ||
              number(t, 7, &d->fc2) || number(t, 8, &d->peak) || number(t, 9, &d->continuous) ||
              number(t, 10, &d->release);
        if (!bad) {
            d->njoints = (size - 11) / 2;
            for (Py_ssize_t j = 0; j < d->njoints && !bad; j++)
                bad = index_of(t, 11 + 2 * j, &d->qadr[j]) || number(t, 12 + 2 * j, &d->coef[j]);
        }
        Py_DECREF(t);
        if (bad) goto fail;
    }
    for (Py_ssize_t k = 0; k < nr; k++) {
        const RateItem *it = &items[k];
        if (it->qadr >= self->size[Z_QPOS] || it->dof >= self->size[Z_QVEL]) {
            PyErr_Format(PyExc_IndexError,
                         "rate item %zd: qpos address %zd and dof %zd must be below %zd and %zd",
                         k, it->qadr, it->dof, self->size[Z_QPOS], self->size[Z_QVEL]);
            goto fail;
        }
    }
    if (nd > self->size[Z_STATE_ROWS]) {
        PyErr_Format(PyExc_IndexError, "%zd drives, but the state has %zd rows", nd,
                     self->size[Z_STATE_ROWS]);
        goto fail;
    }
    for (Py_ssize_t k = 0; k < nd; k++) {
        const Drive *d = &ds[k];
        int bad = d->p >= self->size[Z_FORCE] || d->i >= self->size[Z_FORCE] ||
                  d->tendon >= self->size[Z_TENDON] || d->actadr >= self->size[Z_ACT];
        for (Py_ssize_t j = 0; j < d->njoints; j++) bad = bad || d->qadr[j] >= self->size[Z_QPOS];
        if (bad) {
            PyErr_Format(PyExc_IndexError,
                         "drive %zd: an actuator (%zd, %zd), tendon %zd, activation %zd or joint "
                         "index out of range (actuators %zd, tendons %zd, activations %zd, qpos %zd)",
                         k, d->p, d->i, d->tendon, d->actadr, self->size[Z_FORCE],
                         self->size[Z_TENDON], self->size[Z_ACT], self->size[Z_QPOS]);
            goto fail;
        }
    }
    memcpy(self->rate, items, sizeof(RateItem) * (size_t)nr);
    memcpy(self->drive, ds, sizeof(Drive) * (size_t)nd);
    self->nrate = nr;
    self->ndrive = nd;
    self->limited = limited;
    Py_DECREF(r);
    Py_DECREF(dr);
    Py_RETURN_NONE;
fail:
    Py_DECREF(r);
    Py_DECREF(dr);
    return NULL;
}

/* What a run of steps ended in. */
enum { RUN_OK, RUN_DOMAIN, RUN_MUJOCO };

/* n physics steps of h seconds, called with the GIL released. With controls (n rows of nu)
 * and out (n rows of nsensor), each step k first copies the sensor readings to out's row k
 * and controls' row k to the drive inputs, clears the force-limit flags (as a call of
 * step(1, h) does), and after the step recomputes the position sensors (open_loop). *changed
 * is set if a drive's force limit changed; *done counts the steps completed. */
static int run(Stepper *self, Py_ssize_t n, double h, const double *controls, double *out,
               int *changed_out, Py_ssize_t *done) {
    double *qpos = self->qpos, *qvel = self->qvel, *qfrc = self->qfrc, *loss = self->loss;
    double *force = self->force, *frcrange = self->frcrange, *act = self->act;
    double *state = self->state;
    const int limited = self->limited;
    const Py_ssize_t nu = self->nu, ns = self->nsensor;
    volatile int changed = 0, domain = 0, failed = 0;
    volatile Py_ssize_t k = 0;
    for (Py_ssize_t j = 0; j < self->ndrive; j++) state[j * S_COLUMNS + S_FLAG] = 0.0;
    jmp_buf jump;
    jmp_buf *outer = tl_jump;
    log_fn previous = NULL;
    if (self->set_log != NULL) {
        tl_global = self->get_log != NULL ? self->get_log() : NULL;
        previous = self->set_log(on_log);
        tl_previous = previous;
    }
    tl_jump = &jump;
    if (setjmp(jump) != 0) {
        failed = 1;
    } else {
    for (; k < n && !domain; k++) {
        if (controls != NULL) {
            if (ns) memcpy(out + k * ns, self->sensordata, (size_t)ns * sizeof(double));
            if (nu) memcpy(self->ctrl, controls + k * nu, (size_t)nu * sizeof(double));
            for (Py_ssize_t j = 0; j < self->ndrive; j++) state[j * S_COLUMNS + S_FLAG] = 0.0;
        }
        for (Py_ssize_t r = 0; r < self->nrate; r++) {
            const RateItem *it = &self->rate[r];
            if (it->ripple != 0.0) {
                double x = it->wavenumber * qpos[it->qadr];
                if (isinf(x)) { domain = 1; break; } /* math.sin's ValueError */
                qfrc[it->dof] = it->ripple * sin(x);
            }
            if (it->stribeck != 0.0) {
                double v = qvel[it->dof] * it->inverse_vs;
                loss[it->dof] = it->coulomb + it->stribeck * exp(-v * v);
            }
        }
        if (domain) break;
        self->step(self->m, self->d);
        for (Py_ssize_t j = 0; j < self->ndrive; j++) {
            const Drive *dv = &self->drive[j];
            double *s = &state[j * S_COLUMNS];
            double f = force[dv->p] + force[dv->i];
            int folded = s[S_FOLDED] != 0.0;
            double now = folded ? dv->continuous : dv->peak; /* ThermalLimit.limit */
            double limit = limited ? now : INFINITY;
            double f2 = f * f;
            s[S_N] += 1.0;
            s[S_F2] += f2;
            double a = fabs(f);
            if (a > s[S_PEAK]) s[S_PEAK] = a;
            if (a >= limit * (1.0 - 1e-9)) {
                s[S_AT] += 1.0;
                s[S_FLAG] = 1.0;
                double length = 0.0;
                for (Py_ssize_t q = 0; q < dv->njoints; q++) length += dv->coef[q] * qpos[dv->qadr[q]];
                double fi = dv->gain * act[dv->actadr] + dv->bias * length;
                if (fi > limit)
                    act[dv->actadr] = (limit - dv->bias * length) / dv->gain;
                else if (fi < -limit)
                    act[dv->actadr] = (-limit - dv->bias * length) / dv->gain;
            }
            double heat = s[S_HEAT] + (f * f - dv->fc2) * h;
            heat = heat > 0.0 ? heat : 0.0;
            s[S_HEAT] = heat;
            if (limited) { /* ThermalLimit.update */
                if (folded) {
                    if (heat <= dv->release * dv->capacity) folded = 0;
                } else if (heat >= dv->capacity) {
                    folded = 1;
                }
                s[S_FOLDED] = folded ? 1.0 : 0.0;
                double next = folded ? dv->continuous : dv->peak;
                if (next != limit) {
                    frcrange[2 * dv->tendon] = -next;
                    frcrange[2 * dv->tendon + 1] = next;
                    changed = 1;
                }
            }
            double use = heat / dv->capacity;
            if (use > s[S_USE]) s[S_USE] = use;
        }
        if (controls != NULL) {
            for (int r = 0; r < 3; r++) self->readout[r](self->m, self->d);
        }
    }
    }
    tl_jump = outer;
    if (self->set_log != NULL) {
        self->set_log(previous);
        tl_previous = NULL;
    }
    *changed_out = changed;
    *done = k;
    return failed ? RUN_MUJOCO : domain ? RUN_DOMAIN : RUN_OK;
}

static int ready(Stepper *self) {
    if (self->step == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "the Stepper is not initialized");
        return 0;
    }
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "the Stepper is stepping already (in another thread)");
        return 0;
    }
    return 1;
}

static PyObject *ended(int status) {
    if (status == RUN_MUJOCO) {
        PyErr_Format(MuJoCoError, "%s", tl_message);
        return NULL;
    }
    if (status == RUN_DOMAIN) {
        PyErr_SetString(PyExc_ValueError, "math domain error");
        return NULL;
    }
    return Py_None; /* borrowed: the caller makes its own result */
}

/* step(n, h): n physics steps of h seconds (the model's timestep, for the I^2 t). Returns
 * True if a drive's force limit changed (folded back or released) in them. */
static PyObject *Stepper_step(Stepper *self, PyObject *args) {
    Py_ssize_t n, done;
    double h;
    int changed, status;
    if (!PyArg_ParseTuple(args, "nd", &n, &h)) return NULL;
    if (!ready(self)) return NULL;
    self->busy = 1;
    Py_BEGIN_ALLOW_THREADS
    status = run(self, n, h, NULL, NULL, &changed, &done);
    Py_END_ALLOW_THREADS
    self->busy = 0;
    if (ended(status) == NULL) return NULL;
    return PyBool_FromLong(changed);
}

/* set_open_loop(readout, ctrl, nu, sensordata, nsensor): what open_loop needs besides
 * step's: the addresses of mj_kinematics, mj_tendon and mj_sensorPos, of the drive inputs
 * (nu float64) and of the sensor readings (nsensor float64). */
static PyObject *Stepper_set_open_loop(Stepper *self, PyObject *args) {
    PyObject *fns, *ctrl, *sensordata;
    Py_ssize_t nu, ns;
    if (!PyArg_ParseTuple(args, "OOnOn", &fns, &ctrl, &nu, &sensordata, &ns)) return NULL;
    if (!ready(self)) return NULL;
    if (nu < 0 || ns < 0) {
        PyErr_Format(PyExc_ValueError, "nu and nsensor must be >= 0; got %zd and %zd", nu, ns);
        return NULL;
    }
    PyObject *f = PySequence_Fast(fns, "readout must be a sequence");
    if (!f) return NULL;
    if (PySequence_Fast_GET_SIZE(f) != 3) {
        PyErr_SetString(PyExc_ValueError,
                        "readout has 3 addresses (mj_kinematics, mj_tendon, mj_sensorPos)");
        Py_DECREF(f);
        return NULL;
    }
    void *p[3];
    for (int r = 0; r < 3; r++) {
        p[r] = address(PySequence_Fast_GET_ITEM(f, r), "a readout function");
        if (p[r] == NULL) { Py_DECREF(f); return NULL; }
    }
    Py_DECREF(f);
    void *c = nu ? address(ctrl, "ctrl") : NULL;
    if (nu && c == NULL) return NULL;
    void *sd = ns ? address(sensordata, "sensordata") : NULL;
    if (ns && sd == NULL) return NULL;
    for (int r = 0; r < 3; r++) self->readout[r] = (mj_step_fn)p[r];
    self->ctrl = c;
    self->sensordata = sd;
    self->nu = nu;
    self->nsensor = ns;
    Py_RETURN_NONE;
}

/* open_loop(controls, out, h): one physics step of h seconds per row of controls (steps, nu
 * float64, C order), its readings before each step into out (steps, nsensor), the position
 * sensors recomputed after each: what GantryPhysics.open_loop's Python loop does with step(1,
 * h), in one call with the GIL released. Returns the steps completed. */
static PyObject *Stepper_open_loop(Stepper *self, PyObject *args) {
    Py_buffer controls, out;
    double h;
    if (!PyArg_ParseTuple(args, "y*w*d", &controls, &out, &h)) return NULL;
    PyObject *result = NULL;
    if (!ready(self)) goto done;
    if (self->readout[0] == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "the Stepper's open loop is not set (set_open_loop)");
        goto done;
    }
    Py_ssize_t row = self->nu * (Py_ssize_t)sizeof(double);
    Py_ssize_t n = row ? controls.len / row : 0;
    if (row == 0 || controls.len != n * row ||
        out.len != n * self->nsensor * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError,
                     "controls must hold whole rows of %zd float64 and out %zd float64 per row; "
                     "got %zd and %zd bytes", self->nu, self->nsensor, controls.len, out.len);
        goto done;
    }
    Py_ssize_t steps;
    int changed, status;
    self->busy = 1;
    Py_BEGIN_ALLOW_THREADS
    status = run(self, n, h, (const double *)controls.buf, (double *)out.buf, &changed, &steps);
    Py_END_ALLOW_THREADS
    self->busy = 0;
    if (ended(status) != NULL) result = PyLong_FromSsize_t(steps);
done:
    PyBuffer_Release(&controls);
    PyBuffer_Release(&out);
    return result;
}

static int Stepper_init(Stepper *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"mj_step", "model", "data", "qpos", "qvel", "qfrc_applied",
                         "dof_frictionloss", "actuator_force", "tendon_actfrcrange", "act",
                         "state", "keep", "sizes", "set_log_handler", "get_log_handler", NULL};
    PyObject *o[11], *keep, *sizes, *set_log = NULL, *get_log = NULL;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOOOOOOOOO|OO", kw, &o[0], &o[1], &o[2],
                                     &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10],
                                     &keep, &sizes, &set_log, &get_log))
        return -1;
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "the Stepper is stepping: it cannot be re-initialized");
        return -1;
    }
    Py_ssize_t size[Z_COUNT];
    PyObject *z = PySequence_Fast(sizes, "sizes must be a sequence");
    if (!z) return -1;
    int bad = PySequence_Fast_GET_SIZE(z) != Z_COUNT;
    if (bad)
        PyErr_Format(PyExc_ValueError, "sizes has %d entries (qpos, qvel, actuators, tendons, "
                     "activations, state rows)", Z_COUNT);
    for (Py_ssize_t k = 0; k < Z_COUNT && !bad; k++) bad = index_of(z, k, &size[k]);
    Py_DECREF(z);
    if (bad) return -1;
    void *handlers[2] = {NULL, NULL};
    PyObject *given[2] = {set_log, get_log};
    for (int k = 0; k < 2; k++) {
        if (given[k] == NULL || given[k] == Py_None) continue;
        handlers[k] = address(given[k], kw[13 + k]);
        if (handlers[k] == NULL) return -1;
    }
    void *p[11];
    for (int k = 0; k < 11; k++) {
        p[k] = address(o[k], kw[k]);
        if (p[k] == NULL && k != 9) return -1; /* act: null without activations */
        if (p[k] == NULL) PyErr_Clear();
    }
    self->step = NULL; /* set last: a Stepper half-initialized refuses to step */
    Py_XSETREF(self->keep, Py_NewRef(keep));
    self->m = p[1];
    self->d = p[2];
    self->qpos = p[3];
    self->qvel = p[4];
    self->qfrc = p[5];
    self->loss = p[6];
    self->force = p[7];
    self->frcrange = p[8];
    self->act = p[9];
    self->state = p[10];
    memcpy(self->size, size, sizeof(size));
    self->set_log = (set_log_fn)handlers[0];
    self->get_log = (get_log_fn)handlers[1];
    self->nrate = self->ndrive = 0;
    self->limited = 1;
    for (int r = 0; r < 3; r++) self->readout[r] = NULL; /* set_open_loop again */
    self->ctrl = self->sensordata = NULL;
    self->nu = self->nsensor = 0;
    self->step = (mj_step_fn)p[0];
    return 0;
}

static int Stepper_traverse(Stepper *self, visitproc visit, void *arg) {
    Py_VISIT(self->keep);
    return 0;
}

static int Stepper_clear(Stepper *self) {
    Py_CLEAR(self->keep);
    self->step = NULL;
    return 0;
}

static void Stepper_dealloc(Stepper *self) {
    PyObject_GC_UnTrack(self);
    Stepper_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Stepper_methods[] = {
    {"configure", (PyCFunction)Stepper_configure, METH_VARARGS,
     "configure(rate, drives, limited): the rig's physics-rate forces and the servo drives."},
    {"step", (PyCFunction)Stepper_step, METH_VARARGS,
     "step(n, h) -> bool: n physics steps; True if a drive's force limit changed."},
    {"set_open_loop", (PyCFunction)Stepper_set_open_loop, METH_VARARGS,
     "set_open_loop(readout, ctrl, nu, sensordata, nsensor): what open_loop reads and writes."},
    {"open_loop", (PyCFunction)Stepper_open_loop, METH_VARARGS,
     "open_loop(controls, out, h) -> int: a step per row of controls, readings into out."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "gantry_sim.rig._cphysics.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "n physics steps of a gantry scene with its physics-rate work, in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_traverse = (traverseproc)Stepper_traverse,
    .tp_clear = (inquiry)Stepper_clear,
    .tp_methods = Stepper_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_cphysics",
    "The physics-rate work of GantryPhysics in C (gantry_sim.rig.native).", -1, NULL,
};

PyMODINIT_FUNC PyInit__cphysics(void) {
    if (PyType_Ready(&StepperType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    MuJoCoError = PyErr_NewExceptionWithDoc(
        "gantry_sim.rig._cphysics.MuJoCoError",
        "MuJoCo reported an error inside mj_step (its message).", PyExc_RuntimeError, NULL);
    if (MuJoCoError == NULL || PyModule_AddObjectRef(m, "MuJoCoError", MuJoCoError) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddObjectRef(m, "Stepper", (PyObject *)&StepperType) < 0 ||
        PyModule_AddIntConstant(m, "STATE_COLUMNS", S_COLUMNS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
