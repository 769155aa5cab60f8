/* core.dynamics.DynamicsBetween's torques in compiled code (loaded by ctypes; the numpy loop in
 * core/dynamics.py is the reference and gives the same values to rounding). On the dense check of a
 * 400-waypoint path, 405,000 samples, numpy took 93 ms, this 15 ms. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>

/* tau (K, n) = m u + c x + g, where row r of m, c, g (the columns 0..n-1, n..2n-1, 2n..3n-1 of the
 * divided-difference tables t0..t3, each of 3n columns, t_k row j = f[x_j, ..., x_j+k]) is the
 * cubic t0 + w0 (t1 + w1 (t2 + w2 t3)) through the nodes start[r] .. start[r] + 3, w_k = at[r] -
 * nodes[start[r] + k]. The caller guarantees start[r] + 3 <= the nodes' last index. */
void cubic_torques(int K, int n, const int64_t *start, const double *nodes, const double *t0,
                   const double *t1, const double *t2, const double *t3, const double *at, const double *x,
                   const double *u, double *tau) {
    const size_t width = 3 * (size_t)n;
    for (int r = 0; r < K; r++) {
        const size_t s = (size_t)start[r];
        const double w0 = at[r] - nodes[s], w1 = at[r] - nodes[s + 1], w2 = at[r] - nodes[s + 2];
        const double *a0 = t0 + s * width, *a1 = t1 + s * width, *a2 = t2 + s * width, *a3 = t3 + s * width;
        double *out = tau + (size_t)r * n;
        for (int j = 0; j < n; j++) {
            double v[3];
            for (int q = 0; q < 3; q++) {
                const int i = j + q * n;
                v[q] = a0[i] + w0 * (a1[i] + w1 * (a2[i] + w2 * a3[i]));
            }
            out[j] = v[0] * u[r] + v[1] * x[r] + v[2];
        }
    }
}

/* An importable module, so that the build installs it where the package is (no Python functions). */
static struct PyModuleDef dynamics_module = {PyModuleDef_HEAD_INIT, "_dynamics", NULL, -1, NULL};

PyMODINIT_FUNC PyInit__dynamics(void) { return PyModule_Create(&dynamics_module); }
