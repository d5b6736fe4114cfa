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

static int
int_array(PyObject *seq, int **out, Py_ssize_t *n, const char *what)
{
    PyObject *fast = PySequence_Fast(seq, what);
    if (fast == NULL)
        return -1;
    *n = PySequence_Fast_GET_SIZE(fast);
    *out = PyMem_Malloc(sizeof(int) * (*n > 0 ? *n : 1));
    if (*out == NULL) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t i = 0; i < *n; i++) {
        long v = PyLong_AsLong(PySequence_Fast_GET_ITEM(fast, i));
        if (v == -1 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
        (*out)[i] = (int)v;
    }
    Py_DECREF(fast);
    return 0;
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
    if (self->code != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "a Program is initialized once");
        return -1;
    }
    self->nstate = nstate;
    self->nreg = nreg;
    if (int_array(code, &self->code, &self->ncode, "code must be a sequence") < 0 ||
        int_array(next, &self->next, &self->nnext, "next must be a sequence") < 0 ||
        int_array(fresh, &self->fresh, &self->nfresh, "fresh must be a sequence") < 0)
        return -1;
    PyObject *fast = PySequence_Fast(coef, "coef must be a sequence");
    if (fast == NULL)
        return -1;
    ncoef = PySequence_Fast_GET_SIZE(fast);
    self->coef = PyMem_Malloc(sizeof(double) * (ncoef > 0 ? ncoef : 1));
    if (self->coef == NULL) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t i = 0; i < ncoef; i++) {
        self->coef[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, i));
        if (self->coef[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    self->e_reg = regs[0];
    self->lo_reg = regs[1];
    self->hi_reg = regs[2];
    self->u_reg = regs[3];
    self->ua_reg = regs[4];
    self->ut_reg = regs[5];
    self->mu_reg = regs[6];
    self->pred_reg = regs[7];
    Py_INCREF(internals_type);
    self->internals_type = internals_type;
    Py_INCREF(refuse);
    self->refuse = refuse;
    Py_INCREF(fallback);
    self->fallback = fallback;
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

/* A plain number: a float (or a subclass, numpy's float64) or an int (bool included), whose
 * arithmetic with a float is the float arithmetic done here. */
#define PLAIN(x) (PyFloat_Check(x) || PyLong_Check(x))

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
    if (self->nreg <= STACK_REGISTERS) {
        double reg[STACK_REGISTERS];
        PyObject *obj[STACK_REGISTERS];
        return run(self, args, reg, obj);
    }
    double *reg = PyMem_Malloc(sizeof(double) * self->nreg);
    PyObject **obj = PyMem_Malloc(sizeof(PyObject *) * self->nreg);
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
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyList_GET_ITEM(s, i);
        reg[i] = PyFloat_AsDouble(x);
        if (reg[i] == -1.0 && PyErr_Occurred())
            return NULL;
        obj[i] = x; /* borrowed: s holds it until it is written below */
    }
    reg[self->e_reg] = PyFloat_AsDouble(e);
    reg[self->lo_reg] = PyFloat_AsDouble(lo);
    reg[self->hi_reg] = PyFloat_AsDouble(hi);
    if (PyErr_Occurred())
        return NULL;
    obj[self->e_reg] = e;
    obj[self->lo_reg] = lo;
    obj[self->hi_reg] = hi;

    const int *pc = self->code, *end = self->code + self->ncode;
    const double *pk = self->coef;
    while (pc < end) {
        int op = *pc++, t = *pc++;
        double v;
        obj[t] = NULL;
        switch (op) {
        case OP_LINEAR:
            if (pc[0] == 1 && pk[0] == 1.0)
                obj[t] = obj[pc[1]]; /* "t = x": the object itself */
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
        case OP_CLIP: {
            int x = *pc++, l = *pc++, h = *pc++;
            if (reg[x] < reg[l]) {
                v = reg[l];
                obj[t] = obj[l];
            }
            else if (reg[x] > reg[h]) {
                v = reg[h];
                obj[t] = obj[h];
            }
            else {
                v = reg[x];
                obj[t] = obj[x];
            }
            break;
        }
        default:
            PyErr_Format(PyExc_RuntimeError, "bad kernel operation %d", op);
            return NULL;
        }
        reg[t] = v;
    }

    double u = reg[self->u_reg];
    double z = u;
    for (Py_ssize_t i = 0; i < self->nfresh; i++)
        z += reg[self->fresh[i]];
    /* Every object the step returns or stores is owned from here on: _refuse_nonfinite below
     * runs Python, during which s may change. */
    PyObject *next = PyTuple_New(self->nnext);
    PyObject *signals = PyTuple_New(8);
    if (next == NULL || signals == NULL) {
        Py_XDECREF(next);
        Py_XDECREF(signals);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < self->nnext; i++) {
        PyObject *x = value(reg, obj, self->next[i]);
        if (x == NULL) {
            Py_DECREF(next);
            Py_DECREF(signals);
            return NULL;
        }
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
    for (int i = 0; i < 8; i++)
        failed |= items[i] == NULL;
    for (int i = 0; i < 8; i++) {
        if (items[i] == NULL)  /* a slot of a new tuple is NULL until set */
            continue;
        PyTuple_SET_ITEM(signals, i, items[i]);
    }
    if (failed) {
        Py_DECREF(next);
        Py_DECREF(signals);
        return NULL;
    }
    if (z - z != 0.0) {
        PyObject *uo = PyFloat_FromDouble(u);
        PyObject *r = uo == NULL ? NULL : PyObject_CallFunctionObjArgs(self->refuse, uo, next, NULL);
        Py_XDECREF(uo);
        if (r == NULL) {
            Py_DECREF(next);
            Py_DECREF(signals);
            return NULL;
        }
        Py_DECREF(r);
    }
    if (PyList_GET_SIZE(s) != n) {
        Py_DECREF(next);
        Py_DECREF(signals);
        PyErr_SetString(PyExc_RuntimeError, "the state list changed size during the step");
        return NULL;
    }
    /* The next state into s, now that nothing can fail: its old items are let go last. */
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyTuple_GET_ITEM(next, i);
        Py_INCREF(x);
        PyObject *old = PyList_GET_ITEM(s, i);
        PyList_SET_ITEM(s, i, x);
        Py_DECREF(old);
    }
    Py_DECREF(next);
    PyObject *call_args = PyTuple_Pack(1, signals);
    Py_DECREF(signals);
    if (call_args == NULL)
        return NULL;
    /* tuple.__new__(Internals, signals), as the Python kernel's _new(Internals, (...)) */
    PyObject *out = PyTuple_Type.tp_new((PyTypeObject *)self->internals_type, call_args, NULL);
    Py_DECREF(call_args);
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
    if (PyType_Ready(&ProgramType) < 0)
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
    return m;
}
