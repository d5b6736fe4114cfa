/* What the two sources of the controllers' C extension share (controllers._ckernel):
 * _ckernel.c, the step kernels' Program and the module, and _ckernel_memory.c, the plug-in
 * RC's PeriodMemory. The operations' numbers below are those of
 * controllers.kernel_lowering.OPCODES (tests/test_controllers/test_export.py reads them
 * here). */
#ifndef CONTROLLERS_CKERNEL_H
#define CONTROLLERS_CKERNEL_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <limits.h>
#include <math.h>

#if defined(__FAST_MATH__)
#error "the controllers' C extension must be built without fast math: its bits are CPython's"
#endif
#if FLT_EVAL_METHOD != 0
#error "the controllers' C extension needs double arithmetic in double precision (FLT_EVAL_METHOD 0)"
#endif

/* Not exported from the extension: shared by its two sources only. */
#if defined(__GNUC__)
#define CK_INTERNAL __attribute__((visibility("hidden")))
#else
#define CK_INTERNAL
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

CK_INTERNAL PyObject *fast_with_array(PyObject *seq, void **out, Py_ssize_t *n, size_t size,
                                      const char *what);
CK_INTERNAL int int_array(PyObject *seq, int **out, Py_ssize_t *n, const char *what);
CK_INTERNAL int fill_doubles(PyObject *fast, double *out, Py_ssize_t n);
CK_INTERNAL int double_array(PyObject *seq, double **out, Py_ssize_t *n, const char *what);
CK_INTERNAL int validate_code(const int *c, Py_ssize_t ncode, Py_ssize_t nreg, Py_ssize_t ncoef,
                              int max_op, const Py_ssize_t *sizes, Py_ssize_t nring,
                              Py_ssize_t *npush);

/* The plug-in RC's period memory type (_ckernel_memory.c). */
CK_INTERNAL extern PyTypeObject MemoryType;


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


#endif /* CONTROLLERS_CKERNEL_H */
