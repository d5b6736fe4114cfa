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

/* Every register index, operation and coefficient count of the program within bounds. */
static int
validate(Program *self, Py_ssize_t ncoef)
{
    Py_ssize_t nreg = self->nreg, used = 0;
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
    const int *c = self->code, *end = self->code + self->ncode;
    while (c < end) {
        if (end - c < 2)
            goto bad;
        int op = *c++, t = *c++;
        if (!REG(t))
            goto bad;
        int fixed = op == OP_SUBTRACTED ? 1 : op == OP_DIFFERENCE ? 2 : op == OP_CLIP ? 3 : 0;
        if (op < OP_LINEAR || op > OP_CLIP || end - c < fixed)
            goto bad;
        for (int i = 0; i < fixed; i++, c++)
            if (!REG(*c))
                goto bad;
        if (op == OP_LINEAR || op == OP_SUBTRACTED || op == OP_NEGATED) {
            if (c >= end || *c < 0 || end - c - 1 < *c)
                goto bad;
            int n = *c++;
            for (int i = 0; i < n; i++, c++)
                if (!REG(*c))
                    goto bad;
            used += n;
        }
    }
    if (used != ncoef)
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
 * the errors' preview E, the learning filter L (a ZPETC: its planned sequence S and its past
 * outputs U), the filtered errors Le and the period memory V, each a ring buffer of fixed
 * length, always full, as the Python reference (controllers.period_memory) keeps them in
 * deques. Its learn(e, refuse) is that reference's, operation for operation in the same
 * order:
 *
 *     E.append(e); S.append(e) (or, at the first step, S and U filled at rest on E[0]);
 *     w = 0.0; w += num[j] * S[-1 - j] ...; w -= den[i] * U[-i] ...; le = w / den[0];
 *     U.append(le); Le.append(le);
 *     held = learned = 0.0;  held += q_t * V[-vback_t]; learned -= q_t * kr * Le[-1 - leback_t];
 *     v = held + learned
 *
 * and its commit(saturated) appends held if saturated else v to V. */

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

typedef struct {
    PyObject_HEAD
    Ring v, le, e, s, u;
    double *num, *den, *q;
    int *vback, *leback;
    Py_ssize_t nnum, nden, ntap, preview;
    double kr, sum_num, sum_den;
    int started;
    /* the learn not yet committed: what undo() needs, and what commit() appends */
    int pending, was_started;
    double e0, s0, u0, le0, v_new, held;
    int ready; /* set once __init__ has validated and stored everything */
} Memory;

static void
Memory_dealloc(Memory *self)
{
    Ring *rings[5] = {&self->v, &self->le, &self->e, &self->s, &self->u};
    for (int i = 0; i < 5; i++)
        PyMem_Free(rings[i]->buf);
    PyMem_Free(self->num);
    PyMem_Free(self->den);
    PyMem_Free(self->q);
    PyMem_Free(self->vback);
    PyMem_Free(self->leback);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

#define MEMORY_LIMIT 10000000 /* entries of one ring at most */

static int
Memory_init(Memory *self, PyObject *args, PyObject *kwds)
{
    PyObject *num, *den, *q, *vback, *leback;
    Py_ssize_t preview, nv, nle, ntap2, ntap3;
    double sum_num, sum_den, kr;
    if (!PyArg_ParseTuple(args, "OOddnOOOdnn", &num, &den, &sum_num, &sum_den, &preview, &q,
                          &vback, &leback, &kr, &nv, &nle))
        return -1;
    if (self->ready || self->num != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "a PeriodMemory is initialized once");
        return -1;
    }
    if (double_array(num, &self->num, &self->nnum, "num must be a sequence") < 0 ||
        double_array(den, &self->den, &self->nden, "den must be a sequence") < 0 ||
        double_array(q, &self->q, &self->ntap, "q must be a sequence") < 0 ||
        int_array(vback, &self->vback, &ntap2, "vback must be a sequence") < 0 ||
        int_array(leback, &self->leback, &ntap3, "leback must be a sequence") < 0)
        return -1;
    int bad = self->nnum < 1 || self->nden < 1 || self->nnum > MEMORY_LIMIT ||
              self->nden > MEMORY_LIMIT || self->den[0] == 0.0 || preview < 0 ||
              preview >= MEMORY_LIMIT || self->ntap < 1 || ntap2 != self->ntap ||
              ntap3 != self->ntap || nv < 1 || nv > MEMORY_LIMIT || nle < 1 ||
              nle > MEMORY_LIMIT;
    for (Py_ssize_t t = 0; !bad && t < self->ntap; t++)
        bad = self->vback[t] < 1 || self->vback[t] > nv || self->leback[t] < 0 ||
              self->leback[t] >= nle;
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "a malformed period memory (a length, a tap's reach or the learning "
                        "filter's leading coefficient out of bounds)");
        return -1;
    }
    Py_ssize_t ns = self->nnum > preview + 1 ? self->nnum : preview + 1;
    if (ring_new(&self->v, nv) < 0 || ring_new(&self->le, nle) < 0 ||
        ring_new(&self->e, preview + 1) < 0 || ring_new(&self->s, ns) < 0 ||
        ring_new(&self->u, self->nden - 1) < 0)
        return -1;
    self->preview = preview;
    self->sum_num = sum_num;
    self->sum_den = sum_den;
    self->kr = kr;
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

/* Take back the learn not yet committed. */
static void
memory_undo(Memory *self)
{
    ring_pop(&self->le, self->le0);
    ring_pop(&self->u, self->u0);
    if (self->was_started)
        ring_pop(&self->s, self->s0);
    else
        self->started = 0;
    ring_pop(&self->e, self->e0);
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
    Ring *S = &self->s, *U = &self->u, *E = &self->e;
    Py_ssize_t p = self->preview;
    self->e0 = ring_push(E, e);
    self->was_started = self->started;
    if (!self->started) { /* the filter at rest on E[0], its sequence E preceded by it */
        double r0 = ring_back(E, p);
        double u0 = r0 * self->sum_num / self->sum_den;
        Py_ssize_t rest = S->n - p - 1;
        for (Py_ssize_t i = 0; i < rest; i++)
            S->buf[i] = r0;
        for (Py_ssize_t j = 0; j <= p; j++)
            S->buf[rest + j] = ring_back(E, p - j);
        S->start = 0;
        for (Py_ssize_t i = 0; i < U->n; i++)
            U->buf[i] = u0;
        U->start = 0;
        self->started = 1;
    }
    else
        self->s0 = ring_push(S, e);
    double w = 0.0;
    for (Py_ssize_t j = 0; j < self->nnum; j++)
        w += self->num[j] * ring_back(S, j);
    for (Py_ssize_t i = 1; i < self->nden; i++)
        w -= self->den[i] * ring_back(U, i - 1);
    double le = w / self->den[0];
    self->u0 = ring_push(U, le);
    self->le0 = ring_push(&self->le, le);
    double held = 0.0, learned = 0.0, kr = self->kr;
    for (Py_ssize_t t = 0; t < self->ntap; t++) {
        double qt = self->q[t];
        held += qt * ring_back(&self->v, self->vback[t] - 1);
        learned -= qt * kr * ring_back(&self->le, self->leback[t]);
    }
    double v = held + learned;
    self->pending = 1;
    self->v_new = v;
    self->held = held;
    if (refuse && !(isfinite(v) && isfinite(le))) {
        memory_undo(self);
        Py_RETURN_NONE;
    }
    return PyFloat_FromDouble(v);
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
    ring_push(&self->v, sat ? self->held : self->v_new);
    self->pending = 0;
    Py_RETURN_NONE;
}

static PyObject *
Memory_reset(Memory *self, PyObject *unused)
{
    if (!memory_ready(self))
        return NULL;
    Ring *rings[5] = {&self->v, &self->le, &self->e, &self->s, &self->u};
    for (int i = 0; i < 5; i++)
        ring_clear(rings[i]);
    self->started = self->pending = 0;
    Py_RETURN_NONE;
}

static PyObject *
Memory_state(Memory *self, PyObject *unused)
{
    if (!memory_ready(self))
        return NULL;
    PyObject *s = NULL, *u = NULL;
    if (self->started) {
        s = ring_tuple(&self->s);
        u = s == NULL ? NULL : ring_tuple(&self->u);
    }
    else {
        s = Py_None;
        u = Py_None;
        Py_INCREF(s);
        Py_INCREF(u);
    }
    PyObject *filter = u == NULL ? NULL : PyTuple_Pack(2, s, u);
    Py_XDECREF(s);
    Py_XDECREF(u);
    if (filter == NULL)
        return NULL;
    PyObject *v = ring_tuple(&self->v);
    PyObject *le = v == NULL ? NULL : ring_tuple(&self->le);
    PyObject *e = le == NULL ? NULL : ring_tuple(&self->e);
    PyObject *out = e == NULL ? NULL : PyTuple_Pack(4, v, le, e, filter);
    Py_XDECREF(v);
    Py_XDECREF(le);
    Py_XDECREF(e);
    Py_DECREF(filter);
    return out;
}

static PyObject *
Memory_load(Memory *self, PyObject *args)
{
    PyObject *v, *le, *e, *s, *u;
    if (!PyArg_ParseTuple(args, "OOOOO", &v, &le, &e, &s, &u))
        return NULL;
    if (!memory_ready(self))
        return NULL;
    if ((s == Py_None) != (u == Py_None)) {
        PyErr_SetString(PyExc_ValueError, "the learning filter's S and U are both None or neither");
        return NULL;
    }
    /* every entry read aside first: a refused load leaves the memory as it was */
    Ring *rings[5] = {&self->v, &self->le, &self->e, &self->s, &self->u};
    PyObject *given[5] = {v, le, e, s, u};
    const char *what[5] = {"V", "Le", "E", "S", "U"};
    double *read[5] = {NULL, NULL, NULL, NULL, NULL};
    int nrings = s == Py_None ? 3 : 5, failed = 0;
    for (int i = 0; i < nrings && !failed; i++) {
        read[i] = PyMem_Malloc(sizeof(double) * (rings[i]->n > 0 ? rings[i]->n : 1));
        if (read[i] == NULL) {
            PyErr_NoMemory();
            failed = 1;
        }
        else if (ring_read(rings[i], given[i], read[i], what[i]) < 0)
            failed = 1;
    }
    if (!failed) {
        for (int i = 0; i < nrings; i++) {
            double *old = rings[i]->buf;
            rings[i]->buf = read[i];
            rings[i]->start = 0;
            read[i] = old;
        }
        if (nrings == 3) {
            ring_clear(&self->s);
            ring_clear(&self->u);
        }
        self->started = nrings == 5;
        self->pending = 0;
    }
    for (int i = 0; i < 5; i++)
        PyMem_Free(read[i]);
    if (failed)
        return NULL;
    Py_RETURN_NONE;
}

static PyObject *
Memory_last(Memory *self, void *closure)
{
    if (!memory_ready(self))
        return NULL;
    return PyFloat_FromDouble(ring_back(&self->v, 0));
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
    .tp_doc = "The plug-in RC's period memory and learning filter (controllers.period_memory).",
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
