/* flexlink C runtime: types, status codes and the runtime API of one compiled model.
 * Hand-written, written once; see flexlink_runtime.c for the macros a model defines before including it. */
#ifndef FLEXLINK_RUNTIME_H
#define FLEXLINK_RUNTIME_H

#define FL_CAT_(a, b) a##_##b
#define FL_CAT(a, b) FL_CAT_(a, b)
#define FL(name) FL_CAT(FLEXLINK_MODEL, name)
#define FLEXLINK_NX (2 * FLEXLINK_NQ)

/* Open-loop torque input (a scenario's [input]), evaluated inside the simulation loop. */
enum { FLEXLINK_ZERO = 0, FLEXLINK_BANG_BANG = 1, FLEXLINK_TABLE = 2, FLEXLINK_RIGID_INVERSE = 3 };
/* Status codes of the forward dynamics and the simulation loop. */
enum { FLEXLINK_OK = 0, FLEXLINK_NONFINITE = 1, FLEXLINK_NOT_SPD = 2, FLEXLINK_STEP_UNDERFLOW = 3,
       FLEXLINK_INTERRUPTED = 4, FLEXLINK_BAD_ARGUMENT = 5 };
typedef struct {
    int kind;              /* FLEXLINK_ZERO ... FLEXLINK_RIGID_INVERSE */
    int n;                 /* TABLE: samples; RIGID_INVERSE: path coefficients */
    const double *t;       /* TABLE: sample times, increasing (n) */
    const double *u;       /* TABLE: n x r torques, row-major; BANG_BANG: amplitude[r], switch[r], stop[r];
                              RIGID_INVERSE: initial[r], final[r], duration[r] (relative joint angles) */
    const double *c;       /* RIGID_INVERSE: path s(v) = sum c_k v^k, k < n, on v = t / duration in [0, 1] */
    const double *p_rigid; /* RIGID_INVERSE: the rigid counterpart's parameter vector */
} flexlink_input;
typedef int (*flexlink_progress)(double fraction);  /* non-zero return interrupts */

/* q'' = M^-1 (B u - F - K q), by an in-place Cholesky factorization of M; returns a status */
int FL(forward_dynamics)(const double *q, const double *qd, const double *u, const double *p, double *qdd);
/* the same in absolute coordinates: z'' = M^-1 (B^ u - F^ - K^ z) */
int FL(abs_forward_dynamics)(const double *z, const double *zd, const double *u, const double *p, double *zdd);
/* state-space right-hand side x' = f(x, u), x = [q; qd] (relative) or [z; zd] (absolute) */
int FL(state_derivative)(const double *x, const double *u, const double *p, double *xdot);
int FL(abs_state_derivative)(const double *x, const double *u, const double *p, double *xdot);
/* one state packed as xu = [q; qd; u] = [x; u] (2 nq + r values): the cheap single call from Python */
int FL(forward_dynamics_xu)(const double *xu, const double *p, double *qdd);
int FL(state_derivative_xu)(const double *xu, const double *p, double *xdot);
/* rigid-counterpart inverse dynamics tau = M q'' + F (p_rigid) */
void FL(rigid_inverse_dynamics)(const double *q, const double *qd, const double *qdd, const double *p_rigid, double *tau);

/* Batched evaluation over n states in one call; rows are contiguous, p advances by p_stride
 * (0: one parameter vector for all).  forward_dynamics_batch returns 0 or 1 + the first failing row. */
long FL(forward_dynamics_batch)(long n, const double *q, const double *qd, const double *u, const double *p,
                                    long p_stride, double *qdd);
#define FLEXLINK_DECLARE_BATCH(fn, size) \
void FL(fn##_batch)(long n, const double *q, const double *qd, const double *p, long p_stride, double *out);
FLEXLINK_BATCH_FUNCTIONS(FLEXLINK_DECLARE_BATCH)
#undef FLEXLINK_DECLARE_BATCH
/* Advance n states x (rows of 2 nq, in place) by `substeps` RK4 steps of h with the torques u (rows of r)
 * held; a failing row keeps its state and gets its status in status[k]; ee (or NULL) the end effector
 * [x, y, vx, vy] after the interval (rows of 4).  Returns the number of failed rows. */
long FL(rk4_hold_batch)(long n, double *x, const double *u, const double *p, long p_stride, double h,
                            long substeps, double *ee, int *status);
/* the same two on `threads` threads (rows taken in blocks from a shared counter): bit-identical results */
long FL(forward_dynamics_batch_threads)(long n, const double *q, const double *qd, const double *u, const double *p,
                                        long p_stride, double *qdd, int threads);
long FL(rk4_hold_batch_threads)(long n, double *x, const double *u, const double *p, long p_stride, double h,
                                long substeps, double *ee, int *status, int threads);
/* the input torques at time t */
void FL(input)(const flexlink_input *in, double t, double *u);

/* Simulate x' = f(x, u(t)) from x0 over [0, t_final] entirely in C and sample x and u at t_out.
 * method 0: RK4 with fixed step dt (last step shortened), cubic Hermite output between steps;
 * method 1: Dormand-Prince 5(4) with error control (rtol, atol), restarted at the breakpoints,
 * cubic Hermite output.  *steps: RK4 steps, or right-hand-side evaluations for method 1.
 * Returns a status; *t_fail is the time reached when it is not FLEXLINK_OK. */
int FL(simulate)(const flexlink_input *in, const double *p, const double *x0, double t_final, int method,
                     double dt, double rtol, double atol, const double *breaks, long n_breaks,
                     const double *t_out, long n_out, double *x_out, double *u_out, long *steps,
                     double *t_fail, flexlink_progress progress);

/* n whole runs at once on `threads` threads: row k is FL(simulate) of the input in[k in_stride], the
 * parameters p + k p_stride and the initial state x0 + k x0_stride (strides 0: shared), progress NULL,
 * into x_out (n x n_out x 2 nq), u_out (n x n_out x r), steps[k], t_fail[k]; status[k] its status.
 * Rows are dealt out one at a time; results bit-identical to FL(simulate) row by row.  Returns the
 * number of rows whose status is not FLEXLINK_OK. */
long FL(simulate_batch_threads)(long n, const flexlink_input *in, long in_stride, const double *p, long p_stride,
                                const double *x0, long x0_stride, double t_final, int method, double dt, double rtol,
                                double atol, const double *breaks, long n_breaks, const double *t_out, long n_out,
                                double *x_out, double *u_out, long *steps, double *t_fail, int *status, int threads);

#endif
