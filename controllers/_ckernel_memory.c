/* The plug-in RC's period memory (controllers.period_memory) in C.
 *
 * A PeriodMemory is the memory of controllers.learning_rc.ReferenceRepetitiveController:
 * ring buffers of fixed length, always full (the memory V, the filtered errors Le, the
 * errors' preview E, the learning filter's sequence S and past outputs U), and the program
 * that steps them. The program is not written here: the constructor takes the memory's
 * numbers and has controllers.memory_lowering.memory_program lower its rows (the same
 * instruction lists the Python reference and the exported C are written from), then checks
 * every register, memory and reach of it. Its learn(e, refuse) runs the section start (the
 * first learn after a reset) or steady, then learn, keeping each append's dropped entry to
 * take it back; its commit(saturated) runs the section commit. */
#include "_ckernel.h"

typedef struct {
    double *buf;
    Py_ssize_t n, start; /* buf[start] is the oldest entry */
} Ring;

/* r[-1 - t], for 0 <= t < n (checked at construction). */
static inline double
ring_back(const Ring *r, Py_ssize_t t)
{
    Py_ssize_t i = r->start + r->n - 1 - t;
    if (i >= r->n)
        i -= r->n;
    return r->buf[i];
}

/* Append x, dropping the oldest entry, which is returned (0.0 for a ring of no entries). */
static inline double
ring_push(Ring *r, double x)
{
    if (r->n == 0)
        return 0.0;
    double old = r->buf[r->start];
    r->buf[r->start] = x;
    r->start = r->start + 1 == r->n ? 0 : r->start + 1;
    return old;
}

/* Take back the last push, whose dropped entry was `old`. */
static inline void
ring_pop(Ring *r, double old)
{
    if (r->n == 0)
        return;
    r->start = r->start == 0 ? r->n - 1 : r->start - 1;
    r->buf[r->start] = old;
}

static int
ring_new(Ring *r, Py_ssize_t n)
{
    r->n = n;
    r->start = 0;
    r->buf = PyMem_Calloc((size_t)(n > 0 ? n : 1), sizeof(double));
    if (r->buf == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

static void
ring_clear(Ring *r)
{
    for (Py_ssize_t i = 0; i < r->n; i++)
        r->buf[i] = 0.0;
    r->start = 0;
}

/* The ring's entries, oldest first, as a tuple of floats. */
static PyObject *
ring_tuple(const Ring *r)
{
    PyObject *t = PyTuple_New(r->n);
    if (t == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < r->n; i++) {
        PyObject *x = PyFloat_FromDouble(ring_back(r, r->n - 1 - i));
        if (x == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, x);
    }
    return t;
}

/* The entries of `seq` (exactly r->n numbers, oldest first) into `out` (r->n doubles). */
static int
ring_read(const Ring *r, PyObject *seq, double *out, const char *what)
{
    PyObject *fast = PySequence_Fast(seq, what);
    if (fast == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(fast) != r->n) {
        PyErr_Format(PyExc_ValueError, "%s must hold %zd values; got %zd", what, r->n,
                     PySequence_Fast_GET_SIZE(fast));
        Py_DECREF(fast);
        return -1;
    }
    int status = fill_doubles(fast, out, r->n);
    Py_DECREF(fast);
    return status;
}

/* One section of a memory step (controllers.memory_lowering.LoweredSection). */
typedef struct {
    int *code;
    double *coef;
    Py_ssize_t ncode, ncoef, npush;
} Section;

enum { SEC_START, SEC_STEADY, SEC_LEARN, SEC_COMMIT, NSECTIONS };
static const char *const section_names[NSECTIONS] = {"start", "steady", "learn", "commit"};

typedef struct {
    PyObject_HEAD
    Ring *rings;
    Py_ssize_t nring, nstarted; /* the last nstarted rings are filled by the start */
    double *reg;
    Py_ssize_t nreg;
    Section sec[NSECTIONS];
    int e_reg, sat_reg, result_reg;
    int *checked;
    Py_ssize_t nchecked;
    /* the learn not yet committed: each append's ring and dropped entry, for undo() */
    double *dropped;
    int *dropped_ring;
    Py_ssize_t ndropped;
    int started, pending, was_started;
    int tried; /* __init__ was called: a second call is refused */
    int ready; /* set once __init__ has validated and stored everything */
} Memory;

static void
Memory_dealloc(Memory *self)
{
    for (Py_ssize_t i = 0; self->rings != NULL && i < self->nring; i++)
        PyMem_Free(self->rings[i].buf);
    PyMem_Free(self->rings);
    PyMem_Free(self->reg);
    for (int i = 0; i < NSECTIONS; i++) {
        PyMem_Free(self->sec[i].code);
        PyMem_Free(self->sec[i].coef);
    }
    PyMem_Free(self->checked);
    PyMem_Free(self->dropped);
    PyMem_Free(self->dropped_ring);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

#define MEMORY_LIMIT 10000000 /* entries of one ring at most */

/* The int attribute `name` of obj into *out; -1 with Python's error set otherwise. */
static int
int_attribute(PyObject *obj, const char *name, Py_ssize_t *out)
{
    PyObject *x = PyObject_GetAttrString(obj, name);
    if (x == NULL)
        return -1;
    *out = PyLong_AsSsize_t(x);
    Py_DECREF(x);
    return *out == -1 && PyErr_Occurred() ? -1 : 0;
}

/* The int sequence attribute `name` of obj as a new array (freed by the owner). */
static int
int_array_attribute(PyObject *obj, const char *name, int **out, Py_ssize_t *n)
{
    PyObject *x = PyObject_GetAttrString(obj, name);
    if (x == NULL)
        return -1;
    int status = int_array(x, out, n, name);
    Py_DECREF(x);
    return status;
}

/* Section `which` of the lowered memory into self->sec[which]. */
static int
read_section(Memory *self, PyObject *lowered, int which)
{
    PyObject *sec = PyObject_GetAttrString(lowered, section_names[which]);
    if (sec == NULL)
        return -1;
    Section *s = &self->sec[which];
    int status = int_array_attribute(sec, "code", &s->code, &s->ncode);
    if (status == 0) {
        PyObject *coef = PyObject_GetAttrString(sec, "coef");
        status = coef == NULL ? -1 : double_array(coef, &s->coef, &s->ncoef, "coef");
        Py_XDECREF(coef);
    }
    Py_DECREF(sec);
    return status;
}

/* The lowered memory's registers, memories and sections into self: 0, or -1 with Python's
 * error set (ValueError for one out of bounds). */
static int
read_lowered(Memory *self, PyObject *lowered)
{
    Py_ssize_t nreg, nstarted, e, sat, result, nsizes;
    int *sizes = NULL;
    if (int_attribute(lowered, "nreg", &nreg) < 0 || int_attribute(lowered, "e", &e) < 0 ||
        int_attribute(lowered, "saturated", &sat) < 0 ||
        int_attribute(lowered, "result", &result) < 0 ||
        int_attribute(lowered, "started", &nstarted) < 0 ||
        int_array_attribute(lowered, "checked", &self->checked, &self->nchecked) < 0 ||
        int_array_attribute(lowered, "sizes", &sizes, &nsizes) < 0) {
        PyMem_Free(sizes);
        return -1;
    }
    for (int i = 0; i < NSECTIONS; i++)
        if (read_section(self, lowered, i) < 0) {
            PyMem_Free(sizes);
            return -1;
        }
#define REG(r) ((r) >= 0 && (r) < nreg)
    int bad = nreg < 2 || nreg > 1000000 || !REG(e) || !REG(sat) || !REG(result) ||
              nsizes < 1 || nsizes > 64 || nstarted < 0 || nstarted > nsizes;
    for (Py_ssize_t i = 0; !bad && i < self->nchecked; i++)
        bad = !REG(self->checked[i]);
#undef REG
    Py_ssize_t lengths[64];
    for (Py_ssize_t i = 0; !bad && i < nsizes; i++) {
        lengths[i] = sizes[i];
        bad = sizes[i] < 0 || sizes[i] > MEMORY_LIMIT;
    }
    PyMem_Free(sizes);
    bad = bad || lengths[0] < 1; /* V's newest entry is `last` */
    for (int i = 0; !bad && i < NSECTIONS; i++)
        bad = validate_code(self->sec[i].code, self->sec[i].ncode, nreg, self->sec[i].ncoef,
                            OP_SELECT, lengths, nsizes, &self->sec[i].npush) < 0;
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "a malformed period memory (a register, a memory's length, a tap's "
                        "reach or a coefficient count out of bounds)");
        return -1;
    }
    self->rings = PyMem_Calloc((size_t)nsizes, sizeof(Ring));
    if (self->rings == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    self->nring = nsizes;
    for (Py_ssize_t i = 0; i < nsizes; i++)
        if (ring_new(&self->rings[i], lengths[i]) < 0)
            return -1;
    Py_ssize_t first = self->sec[SEC_START].npush > self->sec[SEC_STEADY].npush
                           ? self->sec[SEC_START].npush
                           : self->sec[SEC_STEADY].npush;
    Py_ssize_t most = first + self->sec[SEC_LEARN].npush;
    self->reg = PyMem_Calloc((size_t)nreg, sizeof(double));
    self->dropped = PyMem_Calloc((size_t)(most > 0 ? most : 1), sizeof(double));
    self->dropped_ring = PyMem_Calloc((size_t)(most > 0 ? most : 1), sizeof(int));
    if (self->reg == NULL || self->dropped == NULL || self->dropped_ring == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    self->nreg = nreg;
    self->nstarted = nstarted;
    self->e_reg = (int)e;
    self->sat_reg = (int)sat;
    self->result_reg = (int)result;
    return 0;
}

static int
Memory_init(Memory *self, PyObject *args, PyObject *kwds)
{
    if (self->tried) {
        PyErr_SetString(PyExc_RuntimeError, "a PeriodMemory is initialized once");
        return -1;
    }
    self->tried = 1;
    PyObject *module = PyImport_ImportModule("controllers.memory_lowering");
    if (module == NULL)
        return -1;
    PyObject *lower = PyObject_GetAttrString(module, "memory_program");
    Py_DECREF(module);
    if (lower == NULL)
        return -1;
    PyObject *lowered = PyObject_Call(lower, args, kwds);
    Py_DECREF(lower);
    if (lowered == NULL)
        return -1;
    int status = read_lowered(self, lowered);
    Py_DECREF(lowered);
    if (status < 0)
        return -1;
    self->started = self->pending = 0;
    self->ready = 1;
    return 0;
}

static int
memory_ready(Memory *self)
{
    if (self->ready)
        return 1;
    PyErr_SetString(PyExc_RuntimeError,
                    "the PeriodMemory was not initialized (or its __init__ failed)");
    return 0;
}

/* Run section `which` on the registers and rings; with `keep`, each append's dropped entry
 * is kept for undo() (the capacity counted at init). */
static void
memory_run(Memory *self, int which, int keep)
{
    const Section *sec = &self->sec[which];
    const int *pc = sec->code, *end = sec->code + sec->ncode;
    const double *pk = sec->coef;
    double *reg = self->reg;
    Ring *rings = self->rings;
    while (pc < end) {
        int op = *pc++, t = *pc++;
        switch (op) {
        case OP_LINEAR:
            reg[t] = sum(&pc, &pk, reg);
            break;
        case OP_SUBTRACTED: {
            double b = reg[*pc++];
            reg[t] = b - sum(&pc, &pk, reg);
            break;
        }
        case OP_NEGATED:
            reg[t] = -sum(&pc, &pk, reg);
            break;
        case OP_DIFFERENCE:
            reg[t] = reg[pc[0]] - reg[pc[1]];
            pc += 2;
            break;
        case OP_CLIP: {
            double x = reg[pc[0]], lo = reg[pc[1]], hi = reg[pc[2]];
            reg[t] = x < lo ? lo : (x > hi ? hi : x);
            pc += 3;
            break;
        }
        case OP_TAP: /* t reads */
            for (int i = 0; i < t; i++, pc += 3)
                reg[pc[0]] = ring_back(&rings[pc[1]], pc[2]);
            break;
        case OP_PUSH: {
            double old = ring_push(&rings[t], reg[*pc++]);
            if (keep) {
                self->dropped[self->ndropped] = old;
                self->dropped_ring[self->ndropped++] = t;
            }
            break;
        }
        case OP_PRODUCT:
            reg[t] = reg[*pc++] * *pk++;
            break;
        case OP_QUOTIENT:
            reg[t] = reg[*pc++] / *pk++;
            break;
        case OP_ACCUMULATED: {
            double acc = 0.0;
            int n = *pc++;
            for (int i = 0; i < n; i++)
                acc += *pk++ * reg[*pc++];
            n = *pc++;
            for (int i = 0; i < n; i++)
                acc -= *pk++ * reg[*pc++];
            reg[t] = acc;
            break;
        }
        default: /* OP_SELECT, checked at init */
            reg[t] = reg[pc[0]] != 0.0 ? reg[pc[1]] : reg[pc[2]];
            pc += 3;
            break;
        }
    }
}

/* Take back the learn not yet committed: its appends in reverse. */
static void
memory_undo(Memory *self)
{
    for (Py_ssize_t i = self->ndropped - 1; i >= 0; i--)
        ring_pop(&self->rings[self->dropped_ring[i]], self->dropped[i]);
    self->ndropped = 0;
    self->started = self->was_started;
    self->pending = 0;
}

static PyObject *
Memory_learn(Memory *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "learn(e, refuse) takes 2 arguments (%zd given)", nargs);
        return NULL;
    }
    if (!memory_ready(self))
        return NULL;
    double e = PyFloat_AsDouble(args[0]);
    if (e == -1.0 && PyErr_Occurred())
        return NULL;
    int refuse = PyObject_IsTrue(args[1]);
    if (refuse < 0)
        return NULL;
    if (self->pending) /* a step that neither committed nor undid: it never happened */
        memory_undo(self);
    self->reg[self->e_reg] = e;
    self->ndropped = 0;
    self->was_started = self->started;
    memory_run(self, self->started ? SEC_STEADY : SEC_START, 1);
    self->started = 1;
    memory_run(self, SEC_LEARN, 1);
    self->pending = 1;
    if (refuse) {
        for (Py_ssize_t i = 0; i < self->nchecked; i++) {
            if (!isfinite(self->reg[self->checked[i]])) {
                memory_undo(self);
                Py_RETURN_NONE;
            }
        }
    }
    return PyFloat_FromDouble(self->reg[self->result_reg]);
}

/* Initialized, with a learn not yet committed: 1; else 0, with RuntimeError `message`. */
static int
memory_pending(Memory *self, const char *message)
{
    if (!memory_ready(self))
        return 0;
    if (self->pending)
        return 1;
    PyErr_SetString(PyExc_RuntimeError, message);
    return 0;
}

static PyObject *
Memory_undo(Memory *self, PyObject *unused)
{
    if (!memory_pending(self, "undo() takes back a learn() not yet committed"))
        return NULL;
    memory_undo(self);
    Py_RETURN_NONE;
}

static PyObject *
Memory_commit(Memory *self, PyObject *saturated)
{
    if (!memory_pending(self, "commit() follows a learn()"))
        return NULL;
    int sat = PyObject_IsTrue(saturated);
    if (sat < 0)
        return NULL;
    self->reg[self->sat_reg] = sat ? 1.0 : 0.0;
    memory_run(self, SEC_COMMIT, 0);
    self->pending = 0;
    Py_RETURN_NONE;
}

static PyObject *
Memory_reset(Memory *self, PyObject *unused)
{
    if (!memory_ready(self))
        return NULL;
    for (Py_ssize_t i = 0; i < self->nring; i++)
        ring_clear(&self->rings[i]);
    self->started = self->pending = 0;
    Py_RETURN_NONE;
}

/* Rings first .. first + n - 1 as a tuple of tuples of floats, oldest entry first. */
static PyObject *
rings_tuple(Memory *self, Py_ssize_t first, Py_ssize_t n)
{
    PyObject *t = PyTuple_New(n);
    for (Py_ssize_t i = 0; t != NULL && i < n; i++) {
        PyObject *x = ring_tuple(&self->rings[first + i]);
        if (x == NULL)
            Py_CLEAR(t);
        else
            PyTuple_SET_ITEM(t, i, x);
    }
    return t;
}

static PyObject *
Memory_state(Memory *self, PyObject *unused)
{
    if (!memory_ready(self))
        return NULL;
    Py_ssize_t kept = self->nring - self->nstarted;
    PyObject *filled;
    if (self->started)
        filled = rings_tuple(self, kept, self->nstarted);
    else {
        filled = PyTuple_New(self->nstarted);
        for (Py_ssize_t i = 0; filled != NULL && i < self->nstarted; i++) {
            Py_INCREF(Py_None);
            PyTuple_SET_ITEM(filled, i, Py_None);
        }
    }
    PyObject *out = filled == NULL ? NULL : PyTuple_New(kept + 1);
    for (Py_ssize_t i = 0; out != NULL && i < kept; i++) {
        PyObject *x = ring_tuple(&self->rings[i]);
        if (x == NULL)
            Py_CLEAR(out);
        else
            PyTuple_SET_ITEM(out, i, x);
    }
    if (out == NULL) {
        Py_XDECREF(filled);
        return NULL;
    }
    PyTuple_SET_ITEM(out, kept, filled);
    return out;
}

static PyObject *
Memory_load(Memory *self, PyObject *args)
{
    if (!memory_ready(self))
        return NULL;
    Py_ssize_t n = self->nring, kept = n - self->nstarted;
    if (PyTuple_GET_SIZE(args) != n) {
        PyErr_Format(PyExc_TypeError, "load() takes %zd memories (%zd given)", n,
                     PyTuple_GET_SIZE(args));
        return NULL;
    }
    int nones = 0;
    for (Py_ssize_t i = kept; i < n; i++)
        nones += PyTuple_GET_ITEM(args, i) == Py_None;
    if (nones != 0 && nones != self->nstarted) {
        PyErr_SetString(PyExc_ValueError, "the learning filter's S and U are both None or neither");
        return NULL;
    }
    /* every entry read aside first: a refused load leaves the memory as it was */
    Py_ssize_t nread = nones ? kept : n;
    double **read = PyMem_Calloc((size_t)n, sizeof(double *));
    int failed = read == NULL;
    if (failed)
        PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < nread && !failed; i++) {
        Ring *r = &self->rings[i];
        read[i] = PyMem_Malloc(sizeof(double) * (size_t)(r->n > 0 ? r->n : 1));
        if (read[i] == NULL) {
            PyErr_NoMemory();
            failed = 1;
        }
        else if (ring_read(r, PyTuple_GET_ITEM(args, i), read[i], "each memory") < 0)
            failed = 1;
    }
    if (!failed) {
        for (Py_ssize_t i = 0; i < nread; i++) {
            double *old = self->rings[i].buf;
            self->rings[i].buf = read[i];
            self->rings[i].start = 0;
            read[i] = old;
        }
        for (Py_ssize_t i = nread; i < n; i++)
            ring_clear(&self->rings[i]);
        self->started = nones == 0;
        self->pending = 0;
    }
    for (Py_ssize_t i = 0; read != NULL && i < n; i++)
        PyMem_Free(read[i]);
    PyMem_Free(read);
    if (failed)
        return NULL;
    Py_RETURN_NONE;
}

static PyObject *
Memory_last(Memory *self, void *closure)
{
    if (!memory_ready(self))
        return NULL;
    return PyFloat_FromDouble(ring_back(&self->rings[0], 0));
}

static PyMethodDef Memory_methods[] = {
    {"learn", (PyCFunction)(void (*)(void))Memory_learn, METH_FASTCALL,
     "learn(e, refuse) -> v: this step's shift of the reference, the memory advanced by e; "
     "None (the memory as it was) when refuse is true and v or the filtered error is not "
     "finite."},
    {"undo", (PyCFunction)Memory_undo, METH_NOARGS, "undo(): take back the last learn()."},
    {"commit", (PyCFunction)Memory_commit, METH_O,
     "commit(saturated): append the last learn()'s held memory if saturated, else its v."},
    {"reset", (PyCFunction)Memory_reset, METH_NOARGS, "reset(): every entry zero, at rest."},
    {"state", (PyCFunction)Memory_state, METH_NOARGS,
     "state() -> (V, Le, E, (S, U)): the entries, oldest first (S, U None before a step)."},
    {"load", (PyCFunction)Memory_load, METH_VARARGS,
     "load(V, Le, E, S, U): the entries as state() gives them."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Memory_getset[] = {
    {"last", (getter)Memory_last, NULL, "V[-1], the last entry committed.", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject MemoryType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "controllers._ckernel.PeriodMemory",
    .tp_basicsize = sizeof(Memory),
    .tp_dealloc = (destructor)Memory_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The plug-in RC's period memory and learning filter (controllers.period_memory): "
              "PeriodMemory(num, den, sum_num, sum_den, preview, q, vback, leback, kr, nv, nle), "
              "its program lowered by controllers.memory_lowering.memory_program.",
    .tp_methods = Memory_methods,
    .tp_getset = Memory_getset,
    .tp_init = (initproc)Memory_init,
    .tp_new = PyType_GenericNew,
};