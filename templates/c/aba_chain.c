/* flexlink recursive path: the articulated-body forward dynamics of the chain, O(r).
 * Hand-written, written once, included verbatim after templates/c/noc_chain.c (its flx_link tables, the
 * one-link kernels, flx_z_of_q); the including file defines FLX_NQMAX, FLX_NMAX and FLX_RMAX (its links).
 *
 * The derivation is docs/recursive.md.  Per link i, w_i = [b_i; x_i] with b_i the base (the pin) and
 * x_i = [th_i; lam_i] (absolute angle, modes); the body kernel gives M_i and h_i = C_i w_i' + G_i, the tip
 * kernel the tip Jacobian J_i (in x_i) and a_i = J_i' x_i', so that b_{i+1}'' = b_i'' + J_i x_i'' + a_i.
 * With the pin force of link i+1 on link i written as lam_{i+1} = A_{i+1} b_{i+1}'' + beta_{i+1} (A: the
 * outboard chain's articulated inertia at the pin, 2 x 2; beta its bias force), link i's equations are
 *     N_i w_i'' = c_i + [lam_i; 0],   N_i = M_i + E_i' A_{i+1} E_i,   E_i = [I_2, J_i],
 *     c_i = [0; Q_i] - h_i - E_i' (A_{i+1} a_i + beta_{i+1}),
 * Q_i the known generalized forces on x_i (torques, joint and modal damping, stiffness).  Eliminating x_i''
 * (a Cholesky factorization of N_xx, (1+n) x (1+n)):
 *     A_i = N_bb - N_bx N_xx^-1 N_xb,   beta_i = N_bx N_xx^-1 c_x - c_b,   x_i'' = N_xx^-1 (c_x - N_xb b_i'').
 * Backward over the links for A, beta; forward from the fixed first base for the accelerations. */

#define FLX_NOMAX (FLX_NMAX + 1)

/* q'' = M^-1 (B u - F - K q) by the recursion; 0, or 1 where a block N_xx is not positive
 * definite, which is where M is not (the recursion is a block factorization of M). */
static int flx_aba(const flx_chain *c, const double *q, const double *qd, const double *u, const double *p,
                   double *qdd)
{
    const int r = c->r;
    const double g = p[c->ig];
    double z[FLX_NQMAX], zd[FLX_NQMAX], Q[FLX_NQMAX], zdd[FLX_NQMAX];
    double Ms[FLX_RMAX][FLX_NBMAX * FLX_NBMAX], hs[FLX_RMAX][FLX_NBMAX];
    double Js[FLX_RMAX][2 * FLX_NOMAX], as[FLX_RMAX][2];
    double Y[FLX_RMAX][FLX_NOMAX][3];  /* N_xx^-1 [N_xb, c_x] of each link */
    double vb[2] = {0.0, 0.0}, v[FLX_NBMAX], o[2];
    flx_z_of_q(c, p, q, z);
    flx_z_of_q(c, p, qd, zd);
    /* known generalized forces in Z_D: modal stiffness and Rayleigh damping; the torque and the joint
     * damping of joint i on th_i and, against the tangent at the previous tip, on th_{i-1}, lam_{i-1} */
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        Q[L->zo] = 0.0;
        for (int j = 0; j < L->n; ++j) {
            double s = 0.0;
            for (int k = 0; k < L->n; ++k)
                s += flx_K(L, pl, j, k) * (z[L->zo + 1 + k] + pl[L->ibeta] * zd[L->zo + 1 + k]);
            Q[L->zo + 1 + j] = -s;
        }
    }
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double t = u[i] - p[L->po + L->icj] * qd[i];  /* qd[i]: the relative rate of joint i */
        Q[L->zo] += t;
        if (i > 0) {
            const flx_link *P = &c->link[i - 1];
            Q[P->zo] -= t;
            for (int j = 0; j < P->n; ++j)
                Q[P->zo + 1 + j] -= p[P->po + P->idphiL + j] * t;
        }
    }
    /* forward: base velocities, the link terms and the tip kinematics */
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        const int no = 1 + L->n;
        const double *x = z + L->zo, *xd = zd + L->zo;
        v[0] = vb[0];
        v[1] = vb[1];
        for (int k = 0; k < no; ++k)
            v[2 + k] = xd[k];
        L->body(pl, g, x, v, Ms[i], hs[i]);
        if (i + 1 < r) {
            const double *J = Js[i];
            L->tip(pl, x, xd, o, Js[i], as[i]);
            for (int k = 0; k < no; ++k) {
                vb[0] += J[k] * xd[k];
                vb[1] += J[no + k] * xd[k];
            }
        }
    }
    /* backward: the articulated inertia A (row-major 2 x 2) and bias force beta at each pin */
    double A[4] = {0.0, 0.0, 0.0, 0.0}, beta[2] = {0.0, 0.0};
    for (int i = r - 1; i >= 0; --i) {
        const flx_link *L = &c->link[i];
        const int no = 1 + L->n, nb = 3 + L->n;
        const double *M = Ms[i], *h = hs[i];
        /* zero-initialized only to spare gcc a false may-be-uninitialized warning (no >= 1 fills them) */
        double Nbx[2][FLX_NOMAX] = {0}, Nxx[FLX_NOMAX][FLX_NOMAX] = {0}, Nbb[4], cb[2], cx[FLX_NOMAX] = {0};
        Nbb[0] = M[0];
        Nbb[1] = M[1];
        Nbb[2] = M[nb];
        Nbb[3] = M[nb + 1];
        cb[0] = -h[0];
        cb[1] = -h[1];
        for (int k = 0; k < no; ++k) {
            Nbx[0][k] = M[2 + k];
            Nbx[1][k] = M[nb + 2 + k];
            cx[k] = Q[L->zo + k] - h[2 + k];
            for (int l = 0; l <= k; ++l)
                Nxx[k][l] = M[(2 + k) * nb + 2 + l];
        }
        if (i + 1 < r) {  /* the outboard chain at this link's tip */
            const double *J = Js[i], *a = as[i];
            const double w0 = A[0] * a[0] + A[1] * a[1] + beta[0], w1 = A[2] * a[0] + A[3] * a[1] + beta[1];
            double AJ[2][FLX_NOMAX];
            for (int k = 0; k < 4; ++k)
                Nbb[k] += A[k];
            cb[0] -= w0;
            cb[1] -= w1;
            for (int k = 0; k < no; ++k) {
                AJ[0][k] = A[0] * J[k] + A[1] * J[no + k];
                AJ[1][k] = A[2] * J[k] + A[3] * J[no + k];
                Nbx[0][k] += AJ[0][k];
                Nbx[1][k] += AJ[1][k];
                cx[k] -= J[k] * w0 + J[no + k] * w1;
            }
            for (int k = 0; k < no; ++k)
                for (int l = 0; l <= k; ++l)
                    Nxx[k][l] += J[k] * AJ[0][l] + J[no + k] * AJ[1][l];
        }
        /* N_xx = L L' in place (lower triangle), then Y = N_xx^-1 [N_xb, c_x] */
        for (int j = 0; j < no; ++j) {
            double d = Nxx[j][j];
            for (int k = 0; k < j; ++k)
                d -= Nxx[j][k] * Nxx[j][k];
            if (!(d > 0.0))
                return 1;
            d = sqrt(d);
            Nxx[j][j] = d;
            for (int l = j + 1; l < no; ++l) {
                double s = Nxx[l][j];
                for (int k = 0; k < j; ++k)
                    s -= Nxx[l][k] * Nxx[j][k];
                Nxx[l][j] = s / d;
            }
        }
        double (*Yi)[3] = Y[i];
        for (int k = 0; k < no; ++k) {
            Yi[k][0] = Nbx[0][k];
            Yi[k][1] = Nbx[1][k];
            Yi[k][2] = cx[k];
        }
        for (int k = 0; k < no; ++k)
            for (int m = 0; m < 3; ++m) {
                double s = Yi[k][m];
                for (int l = 0; l < k; ++l)
                    s -= Nxx[k][l] * Yi[l][m];
                Yi[k][m] = s / Nxx[k][k];
            }
        for (int k = no - 1; k >= 0; --k)
            for (int m = 0; m < 3; ++m) {
                double s = Yi[k][m];
                for (int l = k + 1; l < no; ++l)
                    s -= Nxx[l][k] * Yi[l][m];
                Yi[k][m] = s / Nxx[k][k];
            }
        if (i == 0)
            break;  /* the first base is fixed: its pin force is not needed */
        double A2[4] = {Nbb[0], Nbb[1], Nbb[2], Nbb[3]};
        beta[0] = -cb[0];
        beta[1] = -cb[1];
        for (int k = 0; k < no; ++k) {
            A2[0] -= Nbx[0][k] * Yi[k][0];
            A2[1] -= Nbx[0][k] * Yi[k][1];
            A2[2] -= Nbx[1][k] * Yi[k][0];
            A2[3] -= Nbx[1][k] * Yi[k][1];
            beta[0] += Nbx[0][k] * Yi[k][2];
            beta[1] += Nbx[1][k] * Yi[k][2];
        }
        for (int k = 0; k < 4; ++k)
            A[k] = A2[k];
    }
    /* forward: accelerations from the fixed first base */
    double bdd[2] = {0.0, 0.0};
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const int no = 1 + L->n;
        double (*Yi)[3] = Y[i];
        double *xdd = zdd + L->zo;
        for (int k = 0; k < no; ++k)
            xdd[k] = Yi[k][2] - Yi[k][0] * bdd[0] - Yi[k][1] * bdd[1];
        if (i + 1 < r) {
            const double *J = Js[i];
            bdd[0] += as[i][0];
            bdd[1] += as[i][1];
            for (int k = 0; k < no; ++k) {
                bdd[0] += J[k] * xdd[k];
                bdd[1] += J[no + k] * xdd[k];
            }
        }
    }
    /* relative coordinates: theta_i'' = th_i'' - th_{i-1}'' - dphiL_{i-1} . lam_{i-1}'' */
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        double s = zdd[L->zo];
        if (i > 0) {
            const flx_link *P = &c->link[i - 1];
            s -= zdd[P->zo];
            for (int j = 0; j < P->n; ++j)
                s -= p[P->po + P->idphiL + j] * zdd[P->zo + 1 + j];
        }
        qdd[i] = s;
        for (int j = 0; j < L->n; ++j)
            qdd[L->lo + j] = zdd[L->zo + 1 + j];
    }
    return 0;
}

/* The inverse dynamics by the recursive Newton-Euler sweeps over the same link terms (docs/recursive.md):
 * out = M q'' + F (velocity terms, gravity, joint and modal damping; K q left out) in the relative
 * coordinates, for a given motion q, q', q''.  Forward: each link's w_i'' = [b_i''; x_i''] and
 * g_i = M_i w_i'' + h_i, and b_{i+1}'' = b_i'' + J_i x_i'' + a_i (b_1'' = 0).  Backward: the pin force
 * f_i = g_{i,b} + f_{i+1} (f_{r+1} = 0) and the generalized force on x_i, g_{i,x} + J_i' f_{i+1}; then
 * P' of the absolute forces, and the damping, which acts on the relative rates. */
static void flx_rnea(const flx_chain *c, const double *q, const double *qd, const double *qdd, const double *p,
                     double *out)
{
    const int r = c->r;
    const double g = p[c->ig];
    double z[FLX_NQMAX], zd[FLX_NQMAX], zdd[FLX_NQMAX], Qz[FLX_NQMAX];
    double gs[FLX_RMAX][FLX_NBMAX], Js[FLX_RMAX][2 * FLX_NOMAX];
    double M[FLX_NBMAX * FLX_NBMAX], h[FLX_NBMAX], v[FLX_NBMAX], w[FLX_NBMAX], o[2], a[2];
    double vb[2] = {0.0, 0.0}, bdd[2] = {0.0, 0.0}, f[2] = {0.0, 0.0};
    flx_z_of_q(c, p, q, z);
    flx_z_of_q(c, p, qd, zd);
    flx_z_of_q(c, p, qdd, zdd);
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        const int no = 1 + L->n, nb = 3 + L->n;
        const double *x = z + L->zo, *xd = zd + L->zo, *xdd = zdd + L->zo;
        v[0] = vb[0];
        v[1] = vb[1];
        w[0] = bdd[0];
        w[1] = bdd[1];
        for (int k = 0; k < no; ++k) {
            v[2 + k] = xd[k];
            w[2 + k] = xdd[k];
        }
        L->body(pl, g, x, v, M, h);
        for (int k = 0; k < nb; ++k) {
            double s = h[k];
            for (int l = 0; l < nb; ++l)
                s += M[k * nb + l] * w[l];
            gs[i][k] = s;
        }
        if (i + 1 < r) {
            const double *J = Js[i];
            L->tip(pl, x, xd, o, Js[i], a);
            bdd[0] += a[0];
            bdd[1] += a[1];
            for (int k = 0; k < no; ++k) {
                vb[0] += J[k] * xd[k];
                vb[1] += J[no + k] * xd[k];
                bdd[0] += J[k] * xdd[k];
                bdd[1] += J[no + k] * xdd[k];
            }
        }
    }
    for (int i = r - 1; i >= 0; --i) {
        const flx_link *L = &c->link[i];
        const int no = 1 + L->n;
        for (int k = 0; k < no; ++k) {
            double s = gs[i][2 + k];
            if (i + 1 < r)
                s += Js[i][k] * f[0] + Js[i][no + k] * f[1];
            Qz[L->zo + k] = s;
        }
        f[0] += gs[i][0];
        f[1] += gs[i][1];
    }
    flx_Pt(c, p, Qz, 1, out, 1);
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        out[i] += pl[L->icj] * qd[i];
        for (int j = 0; j < L->n; ++j) {
            double s = 0.0;
            for (int k = 0; k < L->n; ++k)
                s += flx_K(L, pl, j, k) * qd[L->lo + k];
            out[L->lo + j] += pl[L->ibeta] * s;
        }
    }
}
