/* flexlink closed-loop driver: fixed-step RK4 of a scheduled closed loop whose right-hand side and
 * desired path are CasADi-generated C functions.  Hand-written, written once.
 *
 * The including glue defines, before including this file:
 *   CL_LAW, CL_LAW_WORK    the law  xdot = law(X, t, p, noise, gains, rd, c)  and its _work function
 *   CL_PATH, CL_PATH_WORK  the path rd = path(t)                              and its _work function
 * (CasADi's calling convention: int f(const double **arg, double **res, long long *iw, double *w, int mem)).
 *
 * Per step: the gains are interpolated linearly (held at the ends) in the point-by-point table `tab`
 * (n_grid rows of m_gain) at the measured scheduled angle X[sched] + noise[sched]; the path is evaluated
 * at t + dt/2 (stages 2 and 3) and at t + dt (stage 4, carried to the next step); the RK4 update is
 * the same expression as the CasADi fold it replaces: X + dt/6 (((k1 + 2 k2) + 2 k3) + k4).
 */
#include <stdlib.h>

typedef long long int cl_int;
int CL_LAW(const double **arg, double **res, cl_int *iw, double *w, int mem);
int CL_LAW_WORK(cl_int *sz_arg, cl_int *sz_res, cl_int *sz_iw, cl_int *sz_w);
int CL_PATH(const double **arg, double **res, cl_int *iw, double *w, int mem);
int CL_PATH_WORK(cl_int *sz_arg, cl_int *sz_res, cl_int *sz_iw, cl_int *sz_w);

static void cl_gains(const double *grid, long n_grid, const double *tab, long m, double s, double *g)
{
    long i, j, lo, hi;
    double f;
    if (n_grid == 1) {
        for (j = 0; j < m; j++) g[j] = tab[j];
        return;
    }
    if (s < grid[0]) s = grid[0];
    if (s > grid[n_grid - 1]) s = grid[n_grid - 1];
    lo = 0;
    hi = n_grid - 1;
    while (hi - lo > 1) {  /* grid[lo] <= s <= grid[hi] */
        i = (lo + hi) / 2;
        if (grid[i] <= s) lo = i; else hi = i;
    }
    f = (s - grid[lo]) / (grid[hi] - grid[lo]);
    for (j = 0; j < m; j++) g[j] = tab[lo * m + j] + f * (tab[hi * m + j] - tab[lo * m + j]);
}

/* Advance xt = [X; t] (nx + 1) by samples x steps RK4 steps of dt; out receives [X; t] after every
 * `steps` steps (samples rows of nx + 1).  noise: nn values per step, step after step.
 * Returns 0, or 1 when a CasADi function fails, 2 when out of memory. */
int flexlink_closed_loop(const double *xt0, const double *p, const double *c, const double *tab,
                         const double *grid, long n_grid, long m_gain, long sched, long nx, long nrd,
                         long nn, double dt, long steps, long samples, const double *noise, double *out)
{
    cl_int a1, r1, iw1, w1, a2, r2, iw2, w2;
    long i, k, s, n_dbl;
    int status = 0;
    double *buf, *X, *k1, *k2, *k3, *k4, *xs, *g, *rd0, *rdh, *rde, *w, t, ts;
    cl_int *iw;
    const double **arg;
    double **res;
    CL_LAW_WORK(&a1, &r1, &iw1, &w1);
    CL_PATH_WORK(&a2, &r2, &iw2, &w2);
    if (a2 > a1) a1 = a2;
    if (r2 > r1) r1 = r2;
    if (iw2 > iw1) iw1 = iw2;
    if (w2 > w1) w1 = w2;
    n_dbl = 6 * nx + m_gain + 3 * nrd + (long)w1 + 1;
    buf = (double *)malloc(sizeof(double) * n_dbl);
    iw = (cl_int *)malloc(sizeof(cl_int) * (iw1 + 1));
    arg = (const double **)malloc(sizeof(double *) * (a1 + 1));
    res = (double **)malloc(sizeof(double *) * (r1 + 1));
    if (!buf || !iw || !arg || !res) {
        status = 2;
        goto done;
    }
    X = buf; k1 = X + nx; k2 = k1 + nx; k3 = k2 + nx; k4 = k3 + nx; xs = k4 + nx;
    g = xs + nx; rd0 = g + m_gain; rdh = rd0 + nrd; rde = rdh + nrd; w = rde + nrd;
    for (i = 0; i < nx; i++) X[i] = xt0[i];
    t = xt0[nx];

#define CL_CALL_PATH(tt, dst) do { ts = (tt); arg[0] = &ts; res[0] = (dst); \
        if (CL_PATH(arg, res, iw, w, 0)) { status = 1; goto done; } } while (0)
#define CL_CALL_LAW(x, tt, rd, dst) do { cl_gains(grid, n_grid, tab, m_gain, (x)[sched] + nz[sched], g); \
        ts = (tt); arg[0] = (x); arg[1] = &ts; arg[2] = p; arg[3] = nz; arg[4] = g; arg[5] = (rd); arg[6] = c; \
        res[0] = (dst); if (CL_LAW(arg, res, iw, w, 0)) { status = 1; goto done; } } while (0)

    for (s = 0; s < samples; s++) {
        CL_CALL_PATH(t, rd0);
        for (k = 0; k < steps; k++) {
            const double *nz = noise + (s * steps + k) * nn;
            double *tmp;
            CL_CALL_PATH(t + dt / 2, rdh);
            CL_CALL_PATH(t + dt, rde);
            CL_CALL_LAW(X, t, rd0, k1);
            for (i = 0; i < nx; i++) xs[i] = X[i] + dt / 2 * k1[i];
            CL_CALL_LAW(xs, t + dt / 2, rdh, k2);
            for (i = 0; i < nx; i++) xs[i] = X[i] + dt / 2 * k2[i];
            CL_CALL_LAW(xs, t + dt / 2, rdh, k3);
            for (i = 0; i < nx; i++) xs[i] = X[i] + dt * k3[i];
            CL_CALL_LAW(xs, t + dt, rde, k4);
            for (i = 0; i < nx; i++) X[i] = X[i] + dt / 6 * (((k1[i] + 2 * k2[i]) + 2 * k3[i]) + k4[i]);
            t = t + dt;
            tmp = rd0; rd0 = rde; rde = tmp;  /* path(t + dt) is the next step's path(t) */
        }
        for (i = 0; i < nx; i++) out[s * (nx + 1) + i] = X[i];
        out[s * (nx + 1) + nx] = t;
    }
#undef CL_CALL_PATH
#undef CL_CALL_LAW
done:
    free(buf);
    free((void *)iw);
    free((void *)arg);
    free((void *)res);
    return status;
}
