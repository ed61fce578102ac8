/* flexlink C runtime: the solver, the inputs, the batch wrappers and the simulation loops, written
 * once for every generated model.  Hand-written (not generated); compiled with each model through a
 * small glue header that defines the model's name and sizes:
 *
 *   FLEXLINK_MODEL            the model's C name (r2_n2_2): every function here is FL(name) = r2_n2_2_name
 *   FLEXLINK_NQ, FLEXLINK_NU  coordinates and inputs (FLEXLINK_NX = 2 FLEXLINK_NQ)
 *   FLEXLINK_BATCH_FUNCTIONS  X(function, output size) for each generated function with a batch wrapper
 *
 * The generated model code (generated/<model>/<name>.c) holds only the model's mathematics.
 */
#include <math.h>
#include "flexlink_runtime.h"

/* ------------------------------------------------------------------ dense SPD solve (Cholesky) */

/* Solve A x = b for symmetric positive definite A (lower triangle used, overwritten by L); b -> x. */
static int FL(cholesky_solve)(double *A, double *b)
{
    for (int j = 0; j < FLEXLINK_NQ; ++j) {
        double d = A[j * FLEXLINK_NQ + j];
        for (int k = 0; k < j; ++k)
            d -= A[j * FLEXLINK_NQ + k] * A[j * FLEXLINK_NQ + k];
        if (!(d > 0.0))
            return FLEXLINK_NOT_SPD;
        d = sqrt(d);
        A[j * FLEXLINK_NQ + j] = d;
        for (int i = j + 1; i < FLEXLINK_NQ; ++i) {
            double s = A[i * FLEXLINK_NQ + j];
            for (int k = 0; k < j; ++k)
                s -= A[i * FLEXLINK_NQ + k] * A[j * FLEXLINK_NQ + k];
            A[i * FLEXLINK_NQ + j] = s / d;
        }
    }
    for (int i = 0; i < FLEXLINK_NQ; ++i) {
        double s = b[i];
        for (int k = 0; k < i; ++k)
            s -= A[i * FLEXLINK_NQ + k] * b[k];
        b[i] = s / A[i * FLEXLINK_NQ + i];
    }
    for (int i = FLEXLINK_NQ - 1; i >= 0; --i) {
        double s = b[i];
        for (int k = i + 1; k < FLEXLINK_NQ; ++k)
            s -= A[k * FLEXLINK_NQ + i] * b[k];
        b[i] = s / A[i * FLEXLINK_NQ + i];
    }
    return FLEXLINK_OK;
}

/* a model that defines FLEXLINK_OWN_FORWARD_DYNAMICS has its own (the recursive path's O(r) recursion) */
#ifndef FLEXLINK_OWN_FORWARD_DYNAMICS
int FL(forward_dynamics)(const double *q, const double *qd, const double *u, const double *p, double *qdd)
{
    double M[FLEXLINK_NQ * FLEXLINK_NQ];
    FL(terms)(q, qd, u, p, M, qdd);
    return FL(cholesky_solve)(M, qdd);
}
#endif

int FL(abs_forward_dynamics)(const double *z, const double *zd, const double *u, const double *p, double *zdd)
{
    double M[FLEXLINK_NQ * FLEXLINK_NQ];
    FL(abs_terms)(z, zd, u, p, M, zdd);
    return FL(cholesky_solve)(M, zdd);
}

int FL(state_derivative)(const double *x, const double *u, const double *p, double *xdot)
{
    for (int i = 0; i < FLEXLINK_NQ; ++i)
        xdot[i] = x[FLEXLINK_NQ + i];
    return FL(forward_dynamics)(x, x + FLEXLINK_NQ, u, p, xdot + FLEXLINK_NQ);
}

/* one state packed as xu = [q; qd; u] = [x; u]: the cheap single call from Python (one buffer, three arguments) */
int FL(forward_dynamics_xu)(const double *xu, const double *p, double *qdd)
{
    return FL(forward_dynamics)(xu, xu + FLEXLINK_NQ, xu + 2 * FLEXLINK_NQ, p, qdd);
}

int FL(state_derivative_xu)(const double *xu, const double *p, double *xdot)
{
    return FL(state_derivative)(xu, xu + 2 * FLEXLINK_NQ, p, xdot);
}

int FL(abs_state_derivative)(const double *x, const double *u, const double *p, double *xdot)
{
    for (int i = 0; i < FLEXLINK_NQ; ++i)
        xdot[i] = x[FLEXLINK_NQ + i];
    return FL(abs_forward_dynamics)(x, x + FLEXLINK_NQ, u, p, xdot + FLEXLINK_NQ);
}

void FL(rigid_inverse_dynamics)(const double *q, const double *qd, const double *qdd, const double *p_rigid, double *tau)
{
    double M[FLEXLINK_NU * FLEXLINK_NU], F[FLEXLINK_NU];
    FL(rigid_terms)(q, qd, p_rigid, M, F);
    for (int i = 0; i < FLEXLINK_NU; ++i) {
        double s = F[i];
        for (int j = 0; j < FLEXLINK_NU; ++j)
            s += M[i * FLEXLINK_NU + j] * qdd[j];
        tau[i] = s;
    }
}

/* ------------------------------------------------------------------ batched evaluation */

/* rows [lo, hi) of the batch; 0 or 1 + the first failing row */
static long FL(fd_rows)(long lo, long hi, const double *q, const double *qd, const double *u, const double *p,
                        long p_stride, double *qdd)
{
    long failed = 0;
    for (long k = lo; k < hi; ++k)
        if (FL(forward_dynamics)(q + k * FLEXLINK_NQ, qd + k * FLEXLINK_NQ, u + k * FLEXLINK_NU, p + k * p_stride,
                                     qdd + k * FLEXLINK_NQ) != FLEXLINK_OK && !failed)
            failed = k + 1;
    return failed;
}

long FL(forward_dynamics_batch)(long n, const double *q, const double *qd, const double *u, const double *p,
                                    long p_stride, double *qdd)
{
    return FL(fd_rows)(0, n, q, qd, u, p, p_stride, qdd);
}
#define FLEXLINK_DEFINE_BATCH(fn, size)                                                                  \
void FL(fn##_batch)(long n, const double *q, const double *qd, const double *p, long p_stride, double *out)  \
{                                                                                                           \
    for (long k = 0; k < n; ++k)                                                                            \
        FL(fn)(q + k * FLEXLINK_NQ, qd + k * FLEXLINK_NQ, p + k * p_stride, out + k * (size));               \
}
FLEXLINK_BATCH_FUNCTIONS(FLEXLINK_DEFINE_BATCH)
#undef FLEXLINK_DEFINE_BATCH

/* ------------------------------------------------------------------ batched RK4 with held torques */

static int FL(finite)(const double *x);

/* Advance n states x (rows of FLEXLINK_NX, in place) by `substeps` RK4 steps of h with the torques u
 * (rows of FLEXLINK_NU) held over the whole interval; p advances by p_stride (0: one vector for all).
 * Each step is the simulation loop's arithmetic: tmp = y + h/2 k, y1 = y + h/6 (k1 + 2 k2 + 2 k3 + k4).
 * A row whose interval fails (a non-finite state or a mass matrix that is not positive definite) keeps
 * the state it started with and gets FLEXLINK_NONFINITE / FLEXLINK_NOT_SPD in status[k]; the others 0.
 * ee (NULL: not wanted) receives the end effector [x, y, vx, vy] at the new state, rows of 4.
 * Returns the number of rows that failed. */
/* rows [lo, hi) of the batch; returns the number of failed rows */
static long FL(rk4_rows)(long lo, long hi, double *x, const double *u, const double *p, long p_stride, double h,
                         long substeps, double *ee, int *status)
{
    long failed = 0;
    for (long k = lo; k < hi; ++k) {
        double y[FLEXLINK_NX], tmp[FLEXLINK_NX], k1[FLEXLINK_NX], k2[FLEXLINK_NX], k3[FLEXLINK_NX],
            k4[FLEXLINK_NX];
        double *xk = x + k * FLEXLINK_NX;
        const double *uk = u + k * FLEXLINK_NU, *pk = p + k * p_stride;
        int st = FLEXLINK_OK, i;
        for (i = 0; i < FLEXLINK_NX; ++i) y[i] = xk[i];
        for (long s = 0; s < substeps && st == FLEXLINK_OK; ++s) {
            if ((st = FL(state_derivative)(y, uk, pk, k1))) break;
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h / 2 * k1[i];
            if ((st = FL(state_derivative)(tmp, uk, pk, k2))) break;
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h / 2 * k2[i];
            if ((st = FL(state_derivative)(tmp, uk, pk, k3))) break;
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * k3[i];
            if ((st = FL(state_derivative)(tmp, uk, pk, k4))) break;
            for (i = 0; i < FLEXLINK_NX; ++i) y[i] = y[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
            if (!FL(finite)(y)) st = FLEXLINK_NONFINITE;
        }
        status[k] = st;
        if (st != FLEXLINK_OK) {
            ++failed;
        } else {
            for (i = 0; i < FLEXLINK_NX; ++i) xk[i] = y[i];
        }
        if (ee)
            FL(end_effector)(xk, xk + FLEXLINK_NQ, pk, ee + 4 * k);
    }
    return failed;
}

long FL(rk4_hold_batch)(long n, double *x, const double *u, const double *p, long p_stride, double h,
                        long substeps, double *ee, int *status)
{
    return FL(rk4_rows)(0, n, x, u, p, p_stride, h, substeps, ee, status);
}

/* ------------------------------------------------------------------ the batches on several threads
 * The rows are dealt out in blocks of FLEXLINK_BLOCK_ROWS from a shared counter: each thread (the
 * caller's among them) takes the next block when it has finished its last, so a core that runs slower
 * (a busy sibling hyperthread, a shared cloud host, a small core) does fewer rows instead of holding
 * the others up at the join, as an even split would.  Every row is computed by the same code as in the
 * one-thread call and no row depends on another, so the results are bit-identical to it whatever the
 * number of threads or the order the blocks are taken in.  A thread that cannot be started leaves its
 * share to the others.  Without POSIX threads (or the GCC/Clang atomic builtins): one thread. */
#if !defined(_WIN32) && (defined(__GNUC__) || defined(__clang__))
#include <pthread.h>
#define FLEXLINK_HAVE_THREADS 1
#endif
#define FLEXLINK_MAX_THREADS 256
/* rows per block: the counter is touched once per block (a few ns against a block's microseconds) */
#define FLEXLINK_BLOCK_ROWS 64

typedef struct {
    long n, p_stride, substeps;
    const double *q, *qd, *u, *p;
    double *out, *ee, h;
    int *status;
    long block;       /* rows per block (0: FLEXLINK_BLOCK_ROWS) */
    const void *ctx;  /* the whole-run batch's arguments (FL(sim_args)) */
    long next;  /* the first row of the next block not yet taken (atomic when threaded) */
} FL(batch);

typedef struct {
    FL(batch) *b;
    long result;  /* fd: 0 or 1 + the first failing row of this thread's blocks; rk4: its failed rows */
} FL(worker);

/* the next block [*lo, *hi) of b's rows, or 0 when none is left */
static int FL(take)(FL(batch) *b, long *lo, long *hi)
{
    const long block = b->block > 0 ? b->block : FLEXLINK_BLOCK_ROWS;
#ifdef FLEXLINK_HAVE_THREADS
    const long k = __atomic_fetch_add(&b->next, block, __ATOMIC_RELAXED);
#else
    const long k = b->next;
    b->next += block;
#endif
    if (k >= b->n)
        return 0;
    *lo = k;
    *hi = k + block < b->n ? k + block : b->n;
    return 1;
}

static void *FL(fd_work)(void *arg)
{
    FL(worker) *w = (FL(worker) *)arg;
    FL(batch) *b = w->b;
    long lo, hi;
    w->result = 0;
    while (FL(take)(b, &lo, &hi)) {
        const long bad = FL(fd_rows)(lo, hi, b->q, b->qd, b->u, b->p, b->p_stride, b->out);
        if (bad && (!w->result || bad < w->result))
            w->result = bad;
    }
    return NULL;
}

static void *FL(rk4_work)(void *arg)
{
    FL(worker) *w = (FL(worker) *)arg;
    FL(batch) *b = w->b;
    long lo, hi;
    w->result = 0;
    while (FL(take)(b, &lo, &hi))
        w->result += FL(rk4_rows)(lo, hi, b->out, b->u, b->p, b->p_stride, b->h, b->substeps, b->ee, b->status);
    return NULL;
}

/* run work on `threads` threads (the caller's is one) over b's rows; the workers' results in w */
static int FL(run_workers)(void *(*work)(void *), FL(batch) *b, FL(worker) *w, int threads)
{
    int nt = threads < 1 ? 1 : threads;
    if (nt > FLEXLINK_MAX_THREADS)
        nt = FLEXLINK_MAX_THREADS;
    for (int t = 0; t < nt; ++t)
        w[t].b = b, w[t].result = 0;
#ifdef FLEXLINK_HAVE_THREADS
    pthread_t tid[FLEXLINK_MAX_THREADS];
    int started[FLEXLINK_MAX_THREADS];
    for (int t = 1; t < nt; ++t)
        started[t] = pthread_create(&tid[t], NULL, work, &w[t]) == 0;
    work(&w[0]);
    for (int t = 1; t < nt; ++t)
        if (started[t])
            pthread_join(tid[t], NULL);
#else
    nt = 1;
    work(&w[0]);
#endif
    return nt;
}

long FL(forward_dynamics_batch_threads)(long n, const double *q, const double *qd, const double *u, const double *p,
                                        long p_stride, double *qdd, int threads)
{
    FL(batch) b = {0};
    FL(worker) w[FLEXLINK_MAX_THREADS];
    b.n = n, b.q = q, b.qd = qd, b.u = u, b.p = p, b.p_stride = p_stride, b.out = qdd;
    const int nt = FL(run_workers)(FL(fd_work), &b, w, threads);
    long first = 0;  /* the first failing row overall, whichever thread computed it */
    for (int t = 0; t < nt; ++t)
        if (w[t].result && (!first || w[t].result < first))
            first = w[t].result;
    return first;
}

long FL(rk4_hold_batch_threads)(long n, double *x, const double *u, const double *p, long p_stride, double h,
                                long substeps, double *ee, int *status, int threads)
{
    FL(batch) b = {0};
    FL(worker) w[FLEXLINK_MAX_THREADS];
    b.n = n, b.out = x, b.u = u, b.p = p, b.p_stride = p_stride, b.h = h, b.substeps = substeps;
    b.ee = ee, b.status = status;
    const int nt = FL(run_workers)(FL(rk4_work), &b, w, threads);
    long failed = 0;
    for (int t = 0; t < nt; ++t)
        failed += w[t].result;
    return failed;
}

/* ------------------------------------------------------------------ inputs */

/* s(v) and its first two derivatives by Horner's rule on the coefficients (as numpy evaluates them) */
static void FL(path)(const double *c, int n, double v, double *s)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0;
    for (int k = n - 1; k >= 0; --k)
        s0 = s0 * v + c[k];
    for (int k = n - 1; k >= 1; --k)
        s1 = s1 * v + k * c[k];
    for (int k = n - 1; k >= 2; --k)
        s2 = s2 * v + (double)k * (k - 1) * c[k];
    s[0] = s0; s[1] = s1; s[2] = s2;
}

void FL(input)(const flexlink_input *in, double t, double *u)
{
    int j;
    switch (in->kind) {
    case FLEXLINK_BANG_BANG:
        for (j = 0; j < FLEXLINK_NU; ++j) {
            const double a = in->u[j], sw = in->u[FLEXLINK_NU + j], st = in->u[2 * FLEXLINK_NU + j];
            u[j] = t < sw ? a : (t < st ? -a : 0.0);
        }
        return;
    case FLEXLINK_TABLE: {
        const int n = in->n;
        if (t <= in->t[0]) {
            for (j = 0; j < FLEXLINK_NU; ++j) u[j] = in->u[j];
            return;
        }
        if (t >= in->t[n - 1]) {
            for (j = 0; j < FLEXLINK_NU; ++j) u[j] = in->u[(n - 1) * FLEXLINK_NU + j];
            return;
        }
        int lo = 0, hi = n - 1;  /* t[lo] <= t < t[hi] */
        while (hi - lo > 1) {
            const int mid = (lo + hi) / 2;
            if (in->t[mid] <= t) lo = mid; else hi = mid;
        }
        const double w = (t - in->t[lo]) / (in->t[hi] - in->t[lo]);
        for (j = 0; j < FLEXLINK_NU; ++j)
            u[j] = in->u[lo * FLEXLINK_NU + j] + w * (in->u[hi * FLEXLINK_NU + j] - in->u[lo * FLEXLINK_NU + j]);
        return;
    }
    case FLEXLINK_RIGID_INVERSE: {
        double q[FLEXLINK_NU], qd[FLEXLINK_NU], qdd[FLEXLINK_NU], s[3];
        for (j = 0; j < FLEXLINK_NU; ++j) {
            const double x0 = in->u[j], dx = in->u[FLEXLINK_NU + j] - x0, T = in->u[2 * FLEXLINK_NU + j];
            double v = t / T;
            v = v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v);
            FL(path)(in->c, in->n, v, s);
            q[j] = x0 + dx * s[0];
            qd[j] = t > T ? 0.0 : dx * s[1] / T;
            qdd[j] = t > T ? 0.0 : dx * s[2] / (T * T);
        }
        FL(rigid_inverse_dynamics)(q, qd, qdd, in->p_rigid, u);
        return;
    }
    default:
        for (j = 0; j < FLEXLINK_NU; ++j) u[j] = 0.0;
    }
}

/* ------------------------------------------------------------------ simulation loops */

static int FL(f)(const flexlink_input *in, const double *p, double t, const double *x, double *xdot)
{
    double u[FLEXLINK_NU];
    FL(input)(in, t, u);
    return FL(state_derivative)(x, u, p, xdot);
}

static int FL(finite)(const double *x)
{
    for (int i = 0; i < FLEXLINK_NX; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* cubic Hermite interpolation of the state on [t0, t1] at ts -> out */
static void FL(hermite)(double t0, double t1, const double *y0, const double *y1, const double *f0,
                            const double *f1, double ts, double *out)
{
    const double h = t1 - t0, s = (ts - t0) / h;
    const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s;
    const double h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
    for (int i = 0; i < FLEXLINK_NX; ++i)
        out[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i];
}

/* write every output time t_out[*k] <= t1 (+1e-12) by interpolation on [t0, t1] */
static void FL(sample)(const flexlink_input *in, double t0, double t1, const double *y0, const double *y1,
                           const double *f0, const double *f1, const double *t_out, long n_out, long *k,
                           double *x_out, double *u_out)
{
    while (*k < n_out && t_out[*k] <= t1 + 1e-12) {
        FL(hermite)(t0, t1, y0, y1, f0, f1, t_out[*k], x_out + *k * FLEXLINK_NX);
        FL(input)(in, t_out[*k], u_out + *k * FLEXLINK_NU);
        ++*k;
    }
}

static int FL(rk4)(const flexlink_input *in, const double *p, const double *x0, double t_final, double dt,
                       const double *t_out, long n_out, double *x_out, double *u_out, long *steps,
                       double *t_fail, flexlink_progress progress)
{
    double y[FLEXLINK_NX], y1[FLEXLINK_NX], tmp[FLEXLINK_NX], f[FLEXLINK_NX], f1[FLEXLINK_NX];
    double k2[FLEXLINK_NX], k3[FLEXLINK_NX], k4[FLEXLINK_NX];
    const long n_steps = (long)ceil(t_final / dt - 1e-9);
    const long report = n_steps / 20 > 1 ? n_steps / 20 : 1;
    double t = 0.0;
    long k = 0;
    int st, i;
    for (i = 0; i < FLEXLINK_NX; ++i) y[i] = x0[i];
    *steps = 0;
    *t_fail = 0.0;
    if ((st = FL(f)(in, p, t, y, f))) return st;
    while (k < n_out && t_out[k] <= 0.0) {
        for (i = 0; i < FLEXLINK_NX; ++i) x_out[k * FLEXLINK_NX + i] = y[i];
        FL(input)(in, t_out[k], u_out + k * FLEXLINK_NU);
        ++k;
    }
    for (long step = 0; step < n_steps; ++step) {
        const double h = dt < t_final - t ? dt : t_final - t;
        *t_fail = t;
        for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h / 2 * f[i];
        if ((st = FL(f)(in, p, t + h / 2, tmp, k2))) return st;
        for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h / 2 * k2[i];
        if ((st = FL(f)(in, p, t + h / 2, tmp, k3))) return st;
        for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * k3[i];
        if ((st = FL(f)(in, p, t + h, tmp, k4))) return st;
        for (i = 0; i < FLEXLINK_NX; ++i) y1[i] = y[i] + h / 6 * (f[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        const double t1 = step < n_steps - 1 ? t + h : t_final;
        if (!FL(finite)(y1)) { *t_fail = t1; return FLEXLINK_NONFINITE; }
        if ((st = FL(f)(in, p, t1, y1, f1))) { *t_fail = t1; return st; }
        FL(sample)(in, t, t1, y, y1, f, f1, t_out, n_out, &k, x_out, u_out);
        t = t1;
        for (i = 0; i < FLEXLINK_NX; ++i) { y[i] = y1[i]; f[i] = f1[i]; }
        *steps = step + 1;
        if (progress && (step + 1) % report == 0 && progress(t / t_final)) return FLEXLINK_INTERRUPTED;
    }
    for (; k < n_out; ++k) {
        for (i = 0; i < FLEXLINK_NX; ++i) x_out[k * FLEXLINK_NX + i] = y[i];
        FL(input)(in, t_out[k], u_out + k * FLEXLINK_NU);
    }
    return FLEXLINK_OK;
}

static double FL(err_norm)(const double *e, const double *y0, const double *y1, double rtol, double atol)
{
    double s = 0.0;
    for (int i = 0; i < FLEXLINK_NX; ++i) {
        const double a = fabs(y0[i]) > fabs(y1[i]) ? fabs(y0[i]) : fabs(y1[i]);
        const double r = e[i] / (atol + rtol * a);
        s += r * r;
    }
    return sqrt(s / FLEXLINK_NX);
}

/* Dormand-Prince 5(4), local extrapolation, FSAL; Hairer-Norsett-Wanner's starting step and
 * step-size control (safety 0.9, factor in [0.2, 10], no growth right after a rejection). */
static int FL(dopri)(const flexlink_input *in, const double *p, const double *x0, double t_final,
                         double rtol, double atol, const double *breaks, long n_breaks, const double *t_out,
                         long n_out, double *x_out, double *u_out, long *steps, double *t_fail,
                         flexlink_progress progress)
{
    static const double c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9;
    static const double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45, a42 = -56.0 / 15,
        a43 = 32.0 / 9, a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561,
        a54 = -212.0 / 729, a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
        a64 = 49.0 / 176, a65 = -5103.0 / 18656, a71 = 35.0 / 384, a73 = 500.0 / 1113,
        a74 = 125.0 / 192, a75 = -2187.0 / 6784, a76 = 11.0 / 84;
    static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920, e5 = -17253.0 / 339200,
        e6 = 22.0 / 525, e7 = -1.0 / 40;
    double y[FLEXLINK_NX], y1[FLEXLINK_NX], tmp[FLEXLINK_NX], f[FLEXLINK_NX], err[FLEXLINK_NX];
    double k2[FLEXLINK_NX], k3[FLEXLINK_NX], k4[FLEXLINK_NX], k5[FLEXLINK_NX], k6[FLEXLINK_NX], k7[FLEXLINK_NX];
    long k = 0, nfev = 0;
    int st, i;
    double t = 0.0, next_report = 0.05;
    for (i = 0; i < FLEXLINK_NX; ++i) y[i] = x0[i];
    *steps = 0;
    *t_fail = 0.0;
    while (k < n_out && t_out[k] <= 0.0) {
        for (i = 0; i < FLEXLINK_NX; ++i) x_out[k * FLEXLINK_NX + i] = y[i];
        FL(input)(in, t_out[k], u_out + k * FLEXLINK_NU);
        ++k;
    }
    long seg = 0;
    while (t < t_final) {
        /* the segment [t, b): up to the next breakpoint inside (t, t_final) */
        double b = t_final;
        while (seg < n_breaks && breaks[seg] <= t) ++seg;
        if (seg < n_breaks && breaks[seg] < t_final) b = breaks[seg];
        if ((st = FL(f)(in, p, t, y, f))) { *t_fail = t; return st; }
        ++nfev;
        /* starting step */
        double d0 = 0, d1 = 0, d2 = 0;
        for (i = 0; i < FLEXLINK_NX; ++i) {
            const double sc = atol + rtol * fabs(y[i]);
            d0 += (y[i] / sc) * (y[i] / sc);
            d1 += (f[i] / sc) * (f[i] / sc);
        }
        d0 = sqrt(d0 / FLEXLINK_NX); d1 = sqrt(d1 / FLEXLINK_NX);
        double h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
        if (h > b - t) h = b - t;
        for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * f[i];
        if ((st = FL(f)(in, p, t + h, tmp, k2))) { *t_fail = t; return st; }
        ++nfev;
        for (i = 0; i < FLEXLINK_NX; ++i) {
            const double sc = atol + rtol * fabs(y[i]);
            d2 += ((k2[i] - f[i]) / sc) * ((k2[i] - f[i]) / sc);
        }
        d2 = sqrt(d2 / FLEXLINK_NX) / h;
        const double dm = d1 > d2 ? d1 : d2;
        const double h1 = dm <= 1e-15 ? (h * 1e-3 > 1e-6 ? h * 1e-3 : 1e-6) : pow(0.01 / dm, 1.0 / 5);
        h = 100 * h < h1 ? 100 * h : h1;
        int rejected = 0;
        while (t < b) {
            int last = 0;
            if (h >= b - t) { h = b - t; last = 1; }
            if (h < 1e-14 * (fabs(t) > 1.0 ? fabs(t) : 1.0)) { *t_fail = t; *steps = nfev; return FLEXLINK_STEP_UNDERFLOW; }
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * a21 * f[i];
            if ((st = FL(f)(in, p, t + c2 * h, tmp, k2))) goto fail;
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * (a31 * f[i] + a32 * k2[i]);
            if ((st = FL(f)(in, p, t + c3 * h, tmp, k3))) goto fail;
            for (i = 0; i < FLEXLINK_NX; ++i) tmp[i] = y[i] + h * (a41 * f[i] + a42 * k2[i] + a43 * k3[i]);
            if ((st = FL(f)(in, p, t + c4 * h, tmp, k4))) goto fail;
            for (i = 0; i < FLEXLINK_NX; ++i)
                tmp[i] = y[i] + h * (a51 * f[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
            if ((st = FL(f)(in, p, t + c5 * h, tmp, k5))) goto fail;
            for (i = 0; i < FLEXLINK_NX; ++i)
                tmp[i] = y[i] + h * (a61 * f[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
            if ((st = FL(f)(in, p, t + h, tmp, k6))) goto fail;
            for (i = 0; i < FLEXLINK_NX; ++i)
                y1[i] = y[i] + h * (a71 * f[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]);
            const double t1 = last ? b : t + h;
            if ((st = FL(f)(in, p, t1, y1, k7))) goto fail;
            nfev += 6;
            for (i = 0; i < FLEXLINK_NX; ++i)
                err[i] = h * (e1 * f[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
            const double en = FL(finite)(y1) ? FL(err_norm)(err, y, y1, rtol, atol) : INFINITY;
            if (en <= 1.0) {
                FL(sample)(in, t, t1, y, y1, f, k7, t_out, n_out, &k, x_out, u_out);
                t = t1;
                for (i = 0; i < FLEXLINK_NX; ++i) { y[i] = y1[i]; f[i] = k7[i]; }
                double fac = en == 0.0 ? 10.0 : 0.9 * pow(en, -0.2);
                if (fac > 10.0) fac = 10.0;
                if (rejected && fac > 1.0) fac = 1.0;
                h *= fac;
                rejected = 0;
                if (progress && t / t_final >= next_report) {
                    next_report += 0.05;
                    if (progress(t / t_final)) { *t_fail = t; *steps = nfev; return FLEXLINK_INTERRUPTED; }
                }
            } else {
                double fac = isfinite(en) ? 0.9 * pow(en, -0.2) : 0.2;
                h *= fac < 0.2 ? 0.2 : fac;
                rejected = 1;
            }
            continue;
        fail:
            *t_fail = t;
            *steps = nfev;
            return st;
        }
    }
    for (; k < n_out; ++k) {
        for (i = 0; i < FLEXLINK_NX; ++i) x_out[k * FLEXLINK_NX + i] = y[i];
        FL(input)(in, t_out[k], u_out + k * FLEXLINK_NU);
    }
    *steps = nfev;
    return FLEXLINK_OK;
}

int FL(simulate)(const flexlink_input *in, const double *p, const double *x0, double t_final, int method,
                     double dt, double rtol, double atol, const double *breaks, long n_breaks,
                     const double *t_out, long n_out, double *x_out, double *u_out, long *steps,
                     double *t_fail, flexlink_progress progress)
{
    if (!(t_final > 0.0))
        return FLEXLINK_BAD_ARGUMENT;
    if (method == 0)
        return dt > 0.0 ? FL(rk4)(in, p, x0, t_final, dt, t_out, n_out, x_out, u_out, steps, t_fail, progress)
                        : FLEXLINK_BAD_ARGUMENT;
    if (method == 1)
        return rtol > 0.0 && atol > 0.0
                   ? FL(dopri)(in, p, x0, t_final, rtol, atol, breaks, n_breaks, t_out, n_out, x_out, u_out,
                                   steps, t_fail, progress)
                   : FLEXLINK_BAD_ARGUMENT;
    return FLEXLINK_BAD_ARGUMENT;
}


/* ------------------------------------------------------------------ whole runs on several threads
 * Row k is exactly FL(simulate) of in[k * in_stride], p + k p_stride, x0 + k x0_stride (progress NULL:
 * the loops only read it to report), into x_out + k n_out nx, u_out + k n_out r, steps[k], t_fail[k];
 * status[k] its status.  The input structs, p, x0, the breakpoints and t_out are only read, and every
 * row writes its own outputs, so the rows run on any thread in any order with the same results.  A row
 * is a whole run (thousands of steps): the rows are dealt out one at a time. */
typedef struct {
    const flexlink_input *in;
    long in_stride, p_stride, x0_stride, n_breaks, n_out;
    const double *p, *x0, *breaks, *t_out;
    double t_final, dt, rtol, atol;
    int method;
    double *x_out, *u_out, *t_fail;
    long *steps;
    int *status;
} FL(sim_args);

static void *FL(sim_work)(void *arg)
{
    FL(worker) *w = (FL(worker) *)arg;
    FL(batch) *b = w->b;
    const FL(sim_args) *a = (const FL(sim_args) *)b->ctx;
    long lo, hi;
    w->result = 0;
    while (FL(take)(b, &lo, &hi))
        for (long k = lo; k < hi; ++k) {
            const int st = FL(simulate)(a->in + k * a->in_stride, a->p + k * a->p_stride, a->x0 + k * a->x0_stride,
                                        a->t_final, a->method, a->dt, a->rtol, a->atol, a->breaks, a->n_breaks,
                                        a->t_out, a->n_out, a->x_out + k * a->n_out * FLEXLINK_NX,
                                        a->u_out + k * a->n_out * FLEXLINK_NU, a->steps + k, a->t_fail + k, NULL);
            a->status[k] = st;
            if (st != FLEXLINK_OK)
                ++w->result;
        }
    return NULL;
}

long FL(simulate_batch_threads)(long n, const flexlink_input *in, long in_stride, const double *p, long p_stride,
                                const double *x0, long x0_stride, double t_final, int method, double dt, double rtol,
                                double atol, const double *breaks, long n_breaks, const double *t_out, long n_out,
                                double *x_out, double *u_out, long *steps, double *t_fail, int *status, int threads)
{
    FL(sim_args) a;
    a.in = in, a.in_stride = in_stride, a.p = p, a.p_stride = p_stride, a.x0 = x0, a.x0_stride = x0_stride;
    a.t_final = t_final, a.method = method, a.dt = dt, a.rtol = rtol, a.atol = atol;
    a.breaks = breaks, a.n_breaks = n_breaks, a.t_out = t_out, a.n_out = n_out;
    a.x_out = x_out, a.u_out = u_out, a.steps = steps, a.t_fail = t_fail, a.status = status;
    FL(batch) b = {0};
    FL(worker) w[FLEXLINK_MAX_THREADS];
    b.n = n, b.block = 1, b.ctx = &a;
    const int nt = FL(run_workers)(FL(sim_work), &b, w, threads);
    long failed = 0;
    for (int t = 0; t < nt; ++t)
        failed += w[t].result;
    return failed;
}
