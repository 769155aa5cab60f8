/* TOPP-RA's two passes over precomputed stage rows, compiled (core.topp.stagewise loads it by ctypes).
 *
 * Stage i (0 <= i < N) has M rows A[i, j] u + B[i, j] x + C[i, j] <= 0 in (u, x) = (path acceleration,
 * squared path speed), the bounds xlo[i] <= x <= xhi[i], |u| <= VAR_MAX, and the reach of the next point
 * K[i + 1, 0] <= x + 2 delta[i] u <= K[i + 1, 1]. For a fixed x the admissible u form an interval
 * [lo(x), hi(x)], with hi - lo concave and piecewise linear in x, so the largest and the smallest
 * admissible x are found exactly by Newton's method from the ends of [xlo, xhi] (as many steps as
 * active rows change). The backward pass gives the controllable sets K (N+1, 2), the forward pass
 * the greedy x (N+1,): the steps, constants and safeguards of core.topp.passes.reachability_pass
 * (toppra 0.6's compute_parameterization with its seidel solver).
 *
 * Returns 0 with K and xs filled; 1 + i when stage i is not controllable (K[i] = NaN); -1 when
 * x_start is outside K[0]; -2 when the forward pass fails.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define VAR_MAX 1e8     /* toppra's seidel wrapper: |u|, x within this range */
#define FLAT 1e-10      /* |A| below it: a row bounds x alone (toppra's seidel TINY) */
#define SLACK 1e-10     /* a row holds to within SLACK (toppra's seidel TINY) */
#define SMALL 1e-5      /* toppra.constants.SMALL */
#define TINY 1e-8       /* toppra.constants.TINY */
#define MAX_TRIES 10    /* toppra.constants.MAX_TRIES */
#define MAX_STEPS 200

/* Rows with |A| <= FLAT bound x alone: narrow [*xl, *xh] by them; 0 if one holds for no x. */
static int x_range(int M, const double *A, const double *B, const double *C, double *xl, double *xh) {
    for (int j = 0; j < M; j++) {
        if (fabs(A[j]) > FLAT) continue;
        if (B[j] > FLAT) {
            double v = -C[j] / B[j];
            if (v < *xh) *xh = v;
        } else if (B[j] < -FLAT) {
            double v = -C[j] / B[j];
            if (v > *xl) *xl = v;
        } else if (C[j] > SLACK) {
            return 0;
        }
    }
    return 1;
}

/* The u interval [*lo, *hi] at x from the rows with |A| > FLAT and the next point's reach, with the
 * slopes d lo / dx, d hi / dx of the active pieces. */
static void interval(int M, const double *A, const double *B, const double *C, double d2, double kmin,
                     double kmax, double x, double *lo, double *hi, double *slo, double *shi) {
    double l = -VAR_MAX, h = VAR_MAX, sl = 0.0, sh = 0.0;
    for (int j = 0; j < M; j++) {
        double a = A[j];
        if (a > FLAT) {
            double v = -(C[j] + B[j] * x) / a;
            if (v < h) { h = v; sh = -B[j] / a; }
        } else if (a < -FLAT) {
            double v = -(C[j] + B[j] * x) / a;
            if (v > l) { l = v; sl = -B[j] / a; }
        }
    }
    if (d2 > 0) {
        double v = (kmax - x) / d2;
        if (v < h) { h = v; sh = -1.0 / d2; }
        v = (kmin - x) / d2;
        if (v > l) { l = v; sl = -1.0 / d2; }
    }
    *lo = l; *hi = h; *slo = sl; *shi = sh;
}

static int admissible(double lo, double hi) { return hi - lo >= -SLACK * (1.0 + fabs(lo) + fabs(hi)); }

/* Largest (top = 1) or smallest (top = 0) x in [xl, xh] with some admissible u; NaN if none. The gap
 * hi - lo is concave in x: Newton's steps from the end of [xl, xh] reach its root from outside. */
static double extreme_x(int top, int M, const double *A, const double *B, const double *C, double d2,
                        double kmin, double kmax, double xl, double xh) {
    if (!(xl <= xh)) return NAN;
    double x = top ? xh : xl;
    for (int step = 0; step < MAX_STEPS; step++) {
        double lo, hi, slo, shi;
        interval(M, A, B, C, d2, kmin, kmax, x, &lo, &hi, &slo, &shi);
        if (admissible(lo, hi)) return x;
        double g = hi - lo, slope = shi - slo, nx;
        if (top) {
            if (slope >= 0) return NAN; /* a lower x only narrows the interval further */
            nx = x - g / slope;
            if (!(nx < x)) nx = nextafter(x, -INFINITY);
            if (nx < xl) return NAN;
        } else {
            if (slope <= 0) return NAN;
            nx = x - g / slope;
            if (!(nx > x)) nx = nextafter(x, INFINITY);
            if (nx > xh) return NAN;
        }
        x = nx;
    }
    return NAN;
}

int topp_passes(int N, int M, const double *A, const double *B, const double *C, const double *xlo,
                const double *xhi, const double *delta, double x_start, double x_end, double *K, double *xs) {
    K[2 * N] = x_end;
    K[2 * N + 1] = x_end;
    for (int i = N - 1; i >= 0; i--) {
        const double *a = A + (size_t)i * M, *b = B + (size_t)i * M, *c = C + (size_t)i * M;
        double d2 = 2.0 * delta[i], kmin = K[2 * (i + 1)], kmax = K[2 * (i + 1) + 1];
        double xl = xlo[i] > -VAR_MAX ? xlo[i] : -VAR_MAX, xh = xhi[i] < VAR_MAX ? xhi[i] : VAR_MAX;
        double x_max = NAN, x_min = NAN;
        if (x_range(M, a, b, c, &xl, &xh)) {
            x_max = extreme_x(1, M, a, b, c, d2, kmin, kmax, xl, xh);
            x_min = extreme_x(0, M, a, b, c, d2, kmin, kmax, xl, xh);
        }
        if (isnan(x_max) || isnan(x_min)) {
            K[2 * i] = NAN;
            K[2 * i + 1] = NAN;
            return 1 + i;
        }
        K[2 * i] = x_min > 0 ? x_min : 0.0;
        K[2 * i + 1] = x_max;
    }
    if (x_start + SMALL < K[0] || K[1] + SMALL < x_start) return -1;
    xs[0] = x_start;
    int tries = 0;
    for (int i = 0; i < N;) {
        const double *a = A + (size_t)i * M, *b = B + (size_t)i * M, *c = C + (size_t)i * M;
        double d2 = 2.0 * delta[i], kmin = K[2 * (i + 1)], kmax = K[2 * (i + 1) + 1];
        double lo, hi, slo, shi, x = xs[i];
        double xl = xlo[i] > -VAR_MAX ? xlo[i] : -VAR_MAX, xh = xhi[i] < VAR_MAX ? xhi[i] : VAR_MAX;
        int ok = x_range(M, a, b, c, &xl, &xh);
        interval(M, a, b, c, d2, kmin, kmax, x, &lo, &hi, &slo, &shi);
        int inside = x >= xl - SLACK * (1.0 + fabs(xl)) && x <= xh + SLACK * (1.0 + fabs(xh));
        if (!(ok && inside && admissible(lo, hi))) { /* slightly infeasible by rounding: a little slower */
            if (tries < MAX_TRIES) {
                double lower = x - TINY, frac = 0.999 * x;
                xs[i] = lower > frac ? lower : frac;
                tries++;
                continue;
            }
            return -2;
        }
        tries = 0;
        double x_next = x + d2 * hi;
        double lower = x_next - TINY, frac = 0.9999 * x_next;
        x_next = lower > frac ? lower : frac;
        if (x_next < kmin) x_next = kmin;
        if (x_next > kmax) x_next = kmax;
        xs[i + 1] = x_next;
        i++;
    }
    return 0;
}

/* The trapezoidal scheme's rows at Np1 grid points (core.topp.constraints.node_rows) from nbox boxes
 * |a u + b x + c| <= bound of width[k] joints each: box k's a, b, c are (Np1, width[k]), C-ordered,
 * and bound (width[k],). Row by row into A, B, C (Np1, M), M = 2 sum(width) + 2: for each box its
 * upper rows a u + b x + c - bound, then its lower rows -a u - b x - c - bound, then x <= x_max and
 * x >= 0; strength[i] = max_j |A[i, j]|. Column blocks written by numpy took 20 ms on 45,000 points. */
void topp_node_rows(int Np1, int nbox, const int *width, const double *const *a, const double *const *b,
                    const double *const *c, const double *const *bound, const double *x_max, double *A,
                    double *B, double *C, double *strength) {
    int M = 2;
    for (int k = 0; k < nbox; k++) M += 2 * width[k];
    for (int i = 0; i < Np1; i++) {
        double *Ar = A + (size_t)i * M, *Br = B + (size_t)i * M, *Cr = C + (size_t)i * M, s = 0.0;
        int j = 0;
        for (int k = 0; k < nbox; k++) {
            int w = width[k];
            const double *ai = a[k] + (size_t)i * w, *bi = b[k] + (size_t)i * w, *ci = c[k] + (size_t)i * w;
            for (int q = 0; q < w; q++) {
                Ar[j + q] = ai[q];
                Br[j + q] = bi[q];
                Cr[j + q] = ci[q] - bound[k][q];
                Ar[j + w + q] = -ai[q];
                Br[j + w + q] = -bi[q];
                Cr[j + w + q] = -ci[q] - bound[k][q];
                if (fabs(ai[q]) > s) s = fabs(ai[q]);
            }
            j += 2 * w;
        }
        Ar[j] = 0.0;
        Ar[j + 1] = 0.0;
        Br[j] = 1.0;
        Br[j + 1] = -1.0;
        Cr[j] = -x_max[i];
        Cr[j + 1] = 0.0;
        strength[i] = s;
    }
}

/* An importable module, so that the build installs it where the package is (no Python functions). */
static struct PyModuleDef stagewise_module = {PyModuleDef_HEAD_INIT, "_stagewise", NULL, -1, NULL};

PyMODINIT_FUNC PyInit__stagewise(void) { return PyModule_Create(&stagewise_module); }
