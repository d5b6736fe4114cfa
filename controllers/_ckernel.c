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
#include "_ckernel.h"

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
PyObject *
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

int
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
int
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
int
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
int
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
