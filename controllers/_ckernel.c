/* The controllers' step kernels (controllers.kernel.compile_step) run in C.
 *
 * A Program is a KernelSpec flattened into registers and a list of rows: the same sums,
 * term for term and in the same order, as the Python source compile_step writes, so that
 * every result has the same bits. Each operation is one IEEE double operation rounded to
 * nearest, as CPython's float does it: the build asks for no contraction into fused
 * multiply-adds (-ffp-contract=off) and no fast math.
 *
 * Its `step(s, e, lo, hi, fault)` is the Python kernel's `kernel(s, e, lo, hi, fault)`:
 * it reads the state list s, computes the rows, checks that the command and the next
 * state are finite (the Python kernel's sum, and the same call to _refuse_nonfinite when
 * the sum is not finite), writes the next state into s and returns the Internals.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <limits.h>
#include <math.h>

#if defined(__FAST_MATH__)
#error "controllers/_ckernel.c must be built without fast math: its bits are CPython's"
#endif
#if FLT_EVAL_METHOD != 0
#error "controllers/_ckernel.c needs double arithmetic in double precision (FLT_EVAL_METHOD 0)"
#endif

enum {
    OP_LINEAR = 0,      /* target n (reg)*n: target = sum of terms */
    OP_SUBTRACTED = 1,  /* target base n (reg)*n: target = base - (sum) */
    OP_NEGATED = 2,     /* target n (reg)*n: target = -(sum) */
    OP_DIFFERENCE = 3,  /* target left right */
    OP_CLIP = 4,        /* target value lo hi */
    /* the memory steps' (controllers.memory_rows), run by a PeriodMemory only */
    OP_TAP = 5,         /* n (target memory back)*n: each target = memory[-1 - back] */
    OP_PUSH = 6,        /* memory value: append, the oldest entry dropped (kept for undo) */
    OP_PRODUCT = 7,     /* target value, one coefficient: target = value * c */
    OP_QUOTIENT = 8,    /* target value, one coefficient: target = value / c */
    OP_ACCUMULATED = 9, /* target n (reg)*n m (reg)*m: 0.0, += c*x n times, -= c*x m times */
    OP_SELECT = 10,     /* target flag then otherwise */
};

typedef struct {
    PyObject_HEAD
    Py_ssize_t nstate, nreg, ncode, nnext, nfresh;
    int e_reg, lo_reg, hi_reg, u_reg, ua_reg, ut_reg, mu_reg, pred_reg;
    int *code;
    double *coef;
    int *next;   /* per next-state entry: its register */
    int *fresh;  /* the registers the finite check sums after u */
    PyObject *internals_type;
    PyObject *refuse;
    PyObject *fallback; /* the Python kernel, for inputs that are not plain numbers */
    int ready;          /* set once __init__ has validated and stored everything */
} Program;

static void
Program_dealloc(Program *self)
{
    PyMem_Free(self->code);
    PyMem_Free(self->coef);
    PyMem_Free(self->next);
    PyMem_Free(self->fresh);
    Py_XDECREF(self->internals_type);
    Py_XDECREF(self->refuse);
    Py_XDECREF(self->fallback);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* `seq` as a fast sequence of *n items, with a new array *out of as many entries of `size`
 * bytes (at least one; freed by the owner's dealloc); NULL, with Python's error set, when
 * `seq` is no sequence or the memory runs out. */
static PyObject *
fast_with_array(PyObject *seq, void **out, Py_ssize_t *n, size_t size, const char *what)
{
    PyObject *fast = PySequence_Fast(seq, what);
    if (fast == NULL)
        return NULL;
    *n = PySequence_Fast_GET_SIZE(fast);
    *out = PyMem_Malloc(size * (size_t)(*n > 0 ? *n : 1));
    if (*out == NULL) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return NULL;
    }
    return fast;
}

static int
int_array(PyObject *seq, int **out, Py_ssize_t *n, const char *what)
{
    PyObject *fast = fast_with_array(seq, (void **)out, n, sizeof(int), what);
    if (fast == NULL)
        return -1;
    for (Py_ssize_t i = 0; i < *n; i++) {
        long v = PyLong_AsLong(PySequence_Fast_GET_ITEM(fast, i));
        if (v == -1 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
        if (v < INT_MIN || v > INT_MAX) { /* never wrapped into a valid-looking index */
            Py_DECREF(fast);
            PyErr_Format(PyExc_ValueError, "%s: %ld is out of bounds", what, v);
            return -1;
        }
        (*out)[i] = (int)v;
    }
    Py_DECREF(fast);
    return 0;
}

/* The n entries of the sequence `fast` (PySequence_Fast's) into out as doubles; -1, with
 * Python's error set, when one is not a number. */
static int
fill_doubles(PyObject *fast, double *out, Py_ssize_t n)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, i));
        if (out[i] == -1.0 && PyErr_Occurred())
            return -1;
    }
    return 0;
}

/* `seq`'s numbers into a new array *out of *n doubles (freed by the owner's dealloc). */
static int
double_array(PyObject *seq, double **out, Py_ssize_t *n, const char *what)
{
    PyObject *fast = fast_with_array(seq, (void **)out, n, sizeof(double), what);
    if (fast == NULL)
        return -1;
    int status = fill_doubles(fast, *out, *n);
    Py_DECREF(fast);
    return status;
}

/* Every register index, operation, memory and coefficient count of the code within bounds:
 * operations up to max_op, registers below nreg, memories below nring (sizes[m] entries
 * each: a tap's reach below it, an append to one of at least one entry), exactly ncoef
 * coefficients read. The appends are counted into *npush. */
static int
validate_code(const int *c, Py_ssize_t ncode, Py_ssize_t nreg, Py_ssize_t ncoef, int max_op,
              const Py_ssize_t *sizes, Py_ssize_t nring, Py_ssize_t *npush)
{
#define REG(r) ((r) >= 0 && (r) < nreg)
#define MEM(m) ((m) >= 0 && (m) < nring)
    const int *end = c + ncode;
    Py_ssize_t used = 0, pushes = 0;
    while (c < end) {
        if (end - c < 2)
            return -1;
        int op = *c++, t = *c++;
        if (op < OP_LINEAR || op > max_op)
            return -1;
        if (op == OP_TAP) { /* t reads: each a target, a memory and a reach */
            if (t < 1 || (end - c) / 3 < t)
                return -1;
            for (int i = 0; i < t; i++, c += 3)
                if (!REG(c[0]) || !MEM(c[1]) || c[2] < 0 || c[2] >= sizes[c[1]])
                    return -1;
            continue;
        }
        if (op == OP_PUSH) {
            if (!MEM(t) || sizes[t] < 1 || end - c < 1 || !REG(*c))
                return -1;
            c++;
            pushes++;
            continue;
        }
        if (!REG(t))
            return -1;
        int fixed = op == OP_SUBTRACTED ? 1
                    : op == OP_DIFFERENCE ? 2
                    : op == OP_CLIP || op == OP_SELECT ? 3
                    : op == OP_PRODUCT || op == OP_QUOTIENT ? 1
                    : 0;
        if (end - c < fixed)
            return -1;
        for (int i = 0; i < fixed; i++, c++)
            if (!REG(*c))
                return -1;
        if (op == OP_PRODUCT || op == OP_QUOTIENT)
            used++;
        int sums = op == OP_LINEAR || op == OP_SUBTRACTED || op == OP_NEGATED ? 1
                   : op == OP_ACCUMULATED ? 2
                   : 0;
        for (int k = 0; k < sums; k++) {
            if (c >= end || *c < 0 || end - c - 1 < *c)
                return -1;
            int n = *c++;
            for (int i = 0; i < n; i++, c++)
                if (!REG(*c))
                    return -1;
            used += n;
        }
    }
    if (used != ncoef)
        return -1;
    *npush = pushes;
    return 0;
#undef MEM
#undef REG
}

/* Every register index, operation and coefficient count of the program within bounds. */
static int
validate(Program *self, Py_ssize_t ncoef)
{
    Py_ssize_t nreg = self->nreg, npush;
#define REG(r) ((r) >= 0 && (r) < nreg)
    /* Each bound alone first, so that no sum below can overflow. */
    if (self->nstate < 0 || self->nstate > 1000000 || nreg < 0 || nreg > 1000000)
        goto bad;
    if (nreg < self->nstate + 3 || nreg + self->nstate > 1000000 || self->nnext != self->nstate)
        goto bad;
    int sig[8] = {self->e_reg, self->lo_reg, self->hi_reg, self->u_reg,
                  self->ua_reg, self->ut_reg, self->mu_reg, self->pred_reg};
    for (int i = 0; i < 8; i++)
        if (!REG(sig[i]))
            goto bad;
    for (Py_ssize_t i = 0; i < self->nnext; i++)
        if (!REG(self->next[i]))
            goto bad;
    for (Py_ssize_t i = 0; i < self->nfresh; i++)
        if (!REG(self->fresh[i]))
            goto bad;
    if (validate_code(self->code, self->ncode, nreg, ncoef, OP_CLIP, NULL, 0, &npush) < 0)
        goto bad;
    return 0;
#undef REG
bad:
    PyErr_SetString(PyExc_ValueError, "a malformed kernel program (a register, an operation "
                                      "or a coefficient count out of bounds)");
    return -1;
}

static int
Program_init(Program *self, PyObject *args, PyObject *kwds)
{
    PyObject *code, *coef, *next, *fresh, *internals_type, *refuse, *fallback;
    Py_ssize_t nstate, nreg, ncoef;
    int regs[8];
    if (!PyArg_ParseTuple(args, "nnOO(iiiiiiii)OOOOO", &nstate, &nreg, &code, &coef, &regs[0],
                          &regs[1], &regs[2], &regs[3], &regs[4], &regs[5], &regs[6],
                          &regs[7], &next, &fresh, &internals_type, &refuse, &fallback))
        return -1;
    if (self->ready || self->code != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "a Program is initialized once");
        return -1;
    }
    self->nstate = nstate;
    self->nreg = nreg;
    if (int_array(code, &self->code, &self->ncode, "code must be a sequence") < 0 ||
        int_array(next, &self->next, &self->nnext, "next must be a sequence") < 0 ||
        int_array(fresh, &self->fresh, &self->nfresh, "fresh must be a sequence") < 0)
        return -1;
    if (double_array(coef, &self->coef, &ncoef, "coef must be a sequence") < 0)
        return -1;
    self->e_reg = regs[0];
    self->lo_reg = regs[1];
    self->hi_reg = regs[2];
    self->u_reg = regs[3];
    self->ua_reg = regs[4];
    self->ut_reg = regs[5];
    self->mu_reg = regs[6];
    self->pred_reg = regs[7];
    if (!PyType_Check(internals_type) ||
        !PyType_IsSubtype((PyTypeObject *)internals_type, &PyTuple_Type) ||
        !PyCallable_Check(refuse) || !PyCallable_Check(fallback)) {
        PyErr_SetString(PyExc_TypeError,
                        "a Program needs a tuple type for its Internals and two callables");
        return -1;
    }
    /* The result is built as tuple.__new__(Internals, signals) is in Python: only for a type
     * tuple.__new__ accepts (its own check, tried here once on an empty tuple), such as a
     * NamedTuple; a type with its own C __new__ (a struct sequence such as os.stat_result)
     * would be left half-built. */
    PyObject *empty = PyTuple_New(0);
    PyObject *probe = empty == NULL ? NULL
        : PyObject_CallMethod((PyObject *)&PyTuple_Type, "__new__", "OO", internals_type, empty);
    Py_XDECREF(empty);
    if (probe == NULL) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError,
                     "a Program's Internals must be a type tuple.__new__ builds (a NamedTuple); "
                     "got %R", internals_type);
        return -1;
    }
    Py_DECREF(probe);
    if (validate(self, ncoef) < 0)
        return -1;
    Py_INCREF(internals_type);
    self->internals_type = internals_type;
    Py_INCREF(refuse);
    self->refuse = refuse;
    Py_INCREF(fallback);
    self->fallback = fallback;
    self->ready = 1;
    return 0;
}

/* The value of a term: c*x, written bare for c = 1 and negated for c = -1, as the Python
 * source writes it. */
static inline double
term(double c, double x)
{
    if (c == 1.0)
        return x;
    if (c == -1.0)
        return -x;
    return c * x;
}

/* A sum of n terms from the code at *pc and the coefficients at *pk, left to right; 0.0
 * when n is 0 (as the source's "0.0"). */
static inline double
sum(const int **pc, const double **pk, const double *reg)
{
    const int *c = *pc;
    const double *k = *pk;
    int n = *c++;
    double acc = 0.0;
    if (n > 0) {
        acc = term(*k++, reg[*c++]);
        for (int i = 1; i < n; i++)
            acc += term(*k++, reg[*c++]);
    }
    *pc = c;
    *pk = k;
    return acc;
}

/* The object register r holds: the one it was read from or clipped to, else a new float. */
static inline PyObject *
value(const double *reg, PyObject *const *obj, int r)
{
    PyObject *o = obj[r];
    if (o != NULL) {
        Py_INCREF(o);
        return o;
    }
    return PyFloat_FromDouble(reg[r]);
}

static PyObject *run(Program *self, PyObject *const *args, double *reg, PyObject **obj);

/* A plain number: a float itself, whose arithmetic is the double arithmetic done here. An
 * int keeps int arithmetic in Python (-0 is 0), a subclass may run Python code to convert:
 * both go to the Python kernel. */
#define PLAIN(x) PyFloat_CheckExact(x)

#define STACK_REGISTERS 256

static PyObject *
Program_step(Program *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "step(s, e, lo, hi, fault) takes 5 arguments (%zd given)",
                     nargs);
        return NULL;
    }
    /* Registers of this call's own: a call re-entered (through _refuse_nonfinite, which
     * runs Python) keeps its values. */
    if (!self->ready) {
        PyErr_SetString(PyExc_RuntimeError,
                        "the Program was not initialized (or its __init__ failed)");
        return NULL;
    }
    /* Every register starts at 0.0: validate() bounds each index, not the order in which
     * the program writes and reads them. */
    if (self->nreg + self->nstate <= STACK_REGISTERS) {
        double reg[STACK_REGISTERS] = {0.0};
        PyObject *obj[STACK_REGISTERS];
        return run(self, args, reg, obj);
    }
    double *reg = PyMem_Calloc((size_t)self->nreg, sizeof(double));
    PyObject **obj = PyMem_Malloc(sizeof(PyObject *) * (self->nreg + self->nstate));
    PyObject *out = NULL;
    if (reg == NULL || obj == NULL)
        PyErr_NoMemory();
    else
        out = run(self, args, reg, obj);
    PyMem_Free(reg);
    PyMem_Free(obj);
    return out;
}

static PyObject *
run(Program *self, PyObject *const *args, double *reg, PyObject **obj)
{
    PyObject *s = args[0], *e = args[1], *lo = args[2], *hi = args[3], *fault = args[4];
    /* Anything but a list of plain numbers and plain-number inputs (a numpy scalar of
     * another width, a Decimal, a string...) goes to the Python kernel, which treats it as
     * Python arithmetic does: computed, or refused with Python's own error. */
    if (!PyList_CheckExact(s) || !PLAIN(e) || !PLAIN(lo) || !PLAIN(hi))
        return PyObject_Vectorcall(self->fallback, args, 5, NULL);
    Py_ssize_t n = self->nstate;
    if (PyList_GET_SIZE(s) != n)
        return PyObject_Vectorcall(self->fallback, args, 5, NULL);
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!PLAIN(PyList_GET_ITEM(s, i)))
            return PyObject_Vectorcall(self->fallback, args, 5, NULL);
    }
    for (Py_ssize_t r = 0; r < self->nreg; r++)
        obj[r] = NULL;
    /* The state's items are held (owned) through the step: nothing that runs below (a
     * collection, a finalizer, _refuse_nonfinite) can free them under us. */
    PyObject **held = obj + self->nreg;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyList_GET_ITEM(s, i);
        Py_INCREF(x);
        held[i] = x;
        reg[i] = PyFloat_AS_DOUBLE(x);
        obj[i] = x;
    }
    reg[self->e_reg] = PyFloat_AS_DOUBLE(e);
    reg[self->lo_reg] = PyFloat_AS_DOUBLE(lo);
    reg[self->hi_reg] = PyFloat_AS_DOUBLE(hi);
    obj[self->e_reg] = e;
    obj[self->lo_reg] = lo;
    obj[self->hi_reg] = hi;

    const int *pc = self->code, *end = self->code + self->ncode;
    const double *pk = self->coef;
    while (pc < end) {
        int op = *pc++, t = *pc++;
        double v;
        PyObject *o = NULL; /* the object the target holds, when it is an operand's */
        switch (op) {
        case OP_LINEAR:
            if (pc[0] == 1 && pk[0] == 1.0)
                o = obj[pc[1]]; /* "t = x": the object itself */
            v = sum(&pc, &pk, reg);
            break;
        case OP_SUBTRACTED: {
            int base = *pc++;
            double b = reg[base];
            v = b - sum(&pc, &pk, reg);
            break;
        }
        case OP_NEGATED:
            v = -sum(&pc, &pk, reg);
            break;
        case OP_DIFFERENCE: {
            int left = *pc++, right = *pc++;
            v = reg[left] - reg[right];
            break;
        }
        default: { /* OP_CLIP, checked at init */
            int x = *pc++, l = *pc++, h = *pc++;
            if (reg[x] < reg[l]) {
                v = reg[l];
                o = obj[l];
            }
            else if (reg[x] > reg[h]) {
                v = reg[h];
                o = obj[h];
            }
            else {
                v = reg[x];
                o = obj[x];
            }
            break;
        }
        }
        reg[t] = v;
        obj[t] = o;
    }

    double u = reg[self->u_reg];
    double z = u;
    for (Py_ssize_t i = 0; i < self->nfresh; i++)
        z += reg[self->fresh[i]];
    PyObject *out = NULL, *next = NULL, *signals = NULL;
    next = PyTuple_New(self->nnext);
    signals = PyTuple_New(8);
    if (next == NULL || signals == NULL)
        goto done;
    for (Py_ssize_t i = 0; i < self->nnext; i++) {
        PyObject *x = value(reg, obj, self->next[i]);
        if (x == NULL)
            goto done;
        PyTuple_SET_ITEM(next, i, x);
    }
    double ua = reg[self->ua_reg];
    PyObject *saturated = ua != u ? Py_True : Py_False;
    Py_INCREF(e);
    Py_INCREF(saturated);
    Py_INCREF(fault);
    PyObject *items[8] = {
        e,
        value(reg, obj, self->u_reg),
        value(reg, obj, self->ua_reg),
        value(reg, obj, self->ut_reg),
        value(reg, obj, self->mu_reg),
        saturated,
        fault,
        value(reg, obj, self->pred_reg),
    };
    int failed = 0;
    for (int i = 0; i < 8; i++) {
        if (items[i] == NULL)  /* a slot of a new tuple is NULL until set */
            failed = 1;
        else
            PyTuple_SET_ITEM(signals, i, items[i]);
    }
    if (failed)
        goto done;
    if (z - z != 0.0) {
        /* the sum is not finite: _refuse_nonfinite raises, unless only the sum overflowed */
        PyObject *r = PyObject_CallFunctionObjArgs(self->refuse, items[1], next, NULL);
        if (r == NULL)
            goto done;
        Py_DECREF(r);
    }
    /* s[:] = next, as the Python kernel writes it (the old items are released after) */
    if (PyList_SetSlice(s, 0, PyList_GET_SIZE(s), next) < 0)
        goto done;
    PyObject *call_args = PyTuple_Pack(1, signals);
    if (call_args == NULL)
        goto done;
    /* tuple.__new__(Internals, signals), as the Python kernel's _new(Internals, (...)) */
    out = PyTuple_Type.tp_new((PyTypeObject *)self->internals_type, call_args, NULL);
    Py_DECREF(call_args);
done:
    Py_XDECREF(next);
    Py_XDECREF(signals);
    for (Py_ssize_t i = 0; i < n; i++)
        Py_DECREF(held[i]);
    return out;
}

static PyMethodDef Program_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Program_step, METH_FASTCALL,
     "step(s, e, lo, hi, fault) -> Internals: one controller sample (compile_step's kernel)."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ProgramType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "controllers._ckernel.Program",
    .tp_basicsize = sizeof(Program),
    .tp_dealloc = (destructor)Program_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A controller step kernel flattened into registers (controllers.kernel).",
    .tp_methods = Program_methods,
    .tp_init = (initproc)Program_init,
    .tp_new = PyType_GenericNew,
};

/* ---- The plug-in RC's period memory (controllers.period_memory) ---------------------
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

static PyTypeObject MemoryType = {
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

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernel",
    "The controllers' step kernels in C, with the Python kernels' bits.", -1, NULL,
};

PyMODINIT_FUNC
PyInit__ckernel(void)
{
    if (PyType_Ready(&ProgramType) < 0 || PyType_Ready(&MemoryType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&ProgramType);
    if (PyModule_AddObject(m, "Program", (PyObject *)&ProgramType) < 0) {
        Py_DECREF(&ProgramType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&MemoryType);
    if (PyModule_AddObject(m, "PeriodMemory", (PyObject *)&MemoryType) < 0) {
        Py_DECREF(&MemoryType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
