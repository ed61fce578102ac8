/* flexlink scalable path: the chain assembled numerically from one-link SFLMB kernels.
 * Hand-written, written once, included verbatim into every scalable-path model (no model names here);
 * the including file defines FLX_NQMAX (its nq) and FLX_NMAX (its most modes on one link).
 *
 * Z = [q_1; ...; q_r], q_i = [X0_i, Y0_i, th_i, lam_i]; the base of link i+1 is the tip of link i, so
 * Z' = T(Z_D) Z_D' with T's rows for (X0_i, Y0_i) the tip Jacobians J_k of the links k < i and the
 * identity on (th_i, lam_i).  Then
 *     M^ = sum_i T_i' M_i T_i,    F^ = sum_i T_i' (M_i T_i' Z_D' + h_i) + damping,
 * where T_i' Z_D' is zero on (th_i, lam_i) and sum_{k<i} J_k' [th_k', lam_k'] on (X0_i, Y0_i).
 * Relative angles q = [theta; Lambda], Z_D = P q: M = P' M^ P and F = P' F^ by suffix sums. */

typedef void (*flx_body_fn)(const double *pl, double g, const double *x, const double *v, double *M, double *h);
typedef void (*flx_tip_fn)(const double *pl, const double *x, const double *xd, double *o, double *J, double *a);
typedef void (*flx_pot_fn)(const double *pl, double g, const double *b, const double *x, double *V);

typedef struct {
    int n;        /* modes */
    int po;       /* the link's parameter slice starts at p[po] */
    int zo;       /* Z_D index of th_i; lam_i follow */
    int lo;       /* q index of lam_i1 */
    int iL, iphiL, idphiL, iK, icj, ibeta;  /* positions inside the slice */
    flx_body_fn body;
    flx_tip_fn tip;
    flx_pot_fn pot;
} flx_link;

typedef struct {
    int r, nq, ig;            /* links, coordinates, index of g in p */
    const flx_link *link;
} flx_chain;

#define FLX_NBMAX (FLX_NMAX + 3)

/* K_jk of a link: the slice stores the upper triangle row by row */
static double flx_K(const flx_link *L, const double *pl, int j, int k)
{
    if (j > k) { int t = j; j = k; k = t; }
    return pl[L->iK + j * L->n - j * (j - 1) / 2 + (k - j)];
}

/* M^ (full, row-major), F^ (with the joint and modal damping), the tips, the tip velocities and the
 * potential, in absolute coordinates; any output may be NULL.
 *
 * A forward pass over the links gives each base's velocity and velocity-dependent acceleration (from
 * the tip kernels) and each link's M_i, h_i (body kernels).  Link i's base block M_i,bb (2 x 2) enters
 * every pair of columns of the links before it, as A_c' M_i,bb A_d with A_c the base Jacobian's column
 * c; summed over i > max(link(c), link(d)) with suffix sums, that is O(nq^2) instead of O(r nq^2).
 * The force on the base, f_i,b, enters the columns before link i the same way. */
static void flx_assemble(const flx_chain *c, const double *z, const double *zd, const double *p,
                         double *MD, double *FD, double *tips, double *tipv, double *V)
{
    const int nq = c->nq, r = c->r;
    const double g = p[c->ig];
    double A[2][FLX_NQMAX];    /* column c: d(tip of link(c))/d z_c, i.e. the base Jacobian of later links */
    int owner[FLX_NQMAX];      /* the link each Z_D column belongs to */
    double base[2] = {0.0, 0.0}, vb[2] = {0.0, 0.0}, ab[2] = {0.0, 0.0};
    double Mi[FLX_NBMAX * FLX_NBMAX], hi[FLX_NBMAX], v[FLX_NBMAX], f[FLX_NBMAX];
    double o[2], J[2 * (FLX_NMAX + 1)], a[2];
    double Sbb[FLX_NQMAX + 1][4];  /* Sbb[i] = sum_{k >= i} M_k,bb (row-major 2 x 2) */
    double Sf[FLX_NQMAX + 1][2];   /* Sf[i] = sum_{k >= i} f_k,b */
    const int dyn = MD || FD;
    if (MD)
        for (int k = 0; k < nq * nq; ++k)
            MD[k] = 0.0;
    if (FD)
        for (int k = 0; k < nq; ++k)
            FD[k] = 0.0;
    if (V)
        *V = 0.0;
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        const int n = L->n, nb = 3 + n, no = 1 + n, zo = L->zo;
        const double *x = z + zo, *xd = zd + zo;
        for (int k = 0; k < no; ++k)
            owner[zo + k] = i;
        if (dyn) {
            v[0] = vb[0];
            v[1] = vb[1];
            for (int k = 0; k < no; ++k)
                v[2 + k] = xd[k];
            L->body(pl, g, x, v, Mi, hi);
            Sbb[i][0] = Mi[0];
            Sbb[i][1] = Mi[1];
            Sbb[i][2] = Mi[nb];
            Sbb[i][3] = Mi[nb + 1];
        }
        if (MD) {
            /* own-own block, and own-earlier through the base: A_c' M_i,bo */
            for (int rr = 0; rr < no; ++rr)
                for (int ss = 0; ss < no; ++ss)
                    MD[(zo + rr) * nq + zo + ss] += Mi[(2 + rr) * nb + 2 + ss];
            for (int cc = 0; cc < zo; ++cc) {
                const double A0 = A[0][cc], A1 = A[1][cc];
                for (int ss = 0; ss < no; ++ss) {
                    const double w = A0 * Mi[2 + ss] + A1 * Mi[nb + 2 + ss];
                    MD[cc * nq + zo + ss] += w;
                    MD[(zo + ss) * nq + cc] += w;
                }
            }
        }
        if (FD) {
            for (int k = 0; k < nb; ++k)
                f[k] = hi[k] + Mi[k * nb] * ab[0] + Mi[k * nb + 1] * ab[1];
            Sf[i][0] = f[0];
            Sf[i][1] = f[1];
            for (int ss = 0; ss < no; ++ss)
                FD[zo + ss] += f[2 + ss];
        }
        if (V) {
            double Vi;
            L->pot(pl, g, base, x, &Vi);
            *V += Vi;
        }
        if (i + 1 == r && !tips && !tipv)
            break;  /* the last tip is only an output */
        L->tip(pl, x, xd, o, J, a);
        for (int k = 0; k < no; ++k) {
            A[0][zo + k] = J[k];
            A[1][zo + k] = J[no + k];
            vb[0] += J[k] * xd[k];
            vb[1] += J[no + k] * xd[k];
        }
        ab[0] += a[0];
        ab[1] += a[1];
        base[0] += o[0];
        base[1] += o[1];
        if (tips) {
            tips[2 * i] = base[0];
            tips[2 * i + 1] = base[1];
        }
        if (tipv) {
            tipv[2 * i] = vb[0];
            tipv[2 * i + 1] = vb[1];
        }
    }
    if (dyn) {
        /* suffix sums: entry i holds the links i .. r-1; entry r is zero */
        for (int k = 0; k < 4; ++k)
            Sbb[r][k] = 0.0;
        Sf[r][0] = Sf[r][1] = 0.0;
        for (int i = r - 1; i >= 0; --i) {
            for (int k = 0; k < 4; ++k)
                Sbb[i][k] += Sbb[i + 1][k];
            if (FD) {
                Sf[i][0] += Sf[i + 1][0];
                Sf[i][1] += Sf[i + 1][1];
            }
        }
    }
    if (MD) {
        /* earlier-earlier: column pair (cc, d), d <= cc, gets A_cc' (sum of M_i,bb over i > owner[cc]) A_d */
        const int last = c->link[r - 1].zo;  /* the last link's columns move no base */
        for (int cc = 0; cc < last; ++cc) {
            const double *S = Sbb[owner[cc] + 1];
            const double w0 = A[0][cc] * S[0] + A[1][cc] * S[2], w1 = A[0][cc] * S[1] + A[1][cc] * S[3];
            for (int d = 0; d < cc; ++d) {
                const double w = w0 * A[0][d] + w1 * A[1][d];
                MD[cc * nq + d] += w;
                MD[d * nq + cc] += w;
            }
            MD[cc * nq + cc] += w0 * A[0][cc] + w1 * A[1][cc];
        }
    }
    if (FD) {
        const int last = c->link[r - 1].zo;
        for (int cc = 0; cc < last; ++cc) {
            const double *S = Sf[owner[cc] + 1];
            FD[cc] += A[0][cc] * S[0] + A[1][cc] * S[1];
        }
    }
    if (!FD)
        return;
    /* joint viscous damping cj_i on the relative rate of joint i, as a generalized force through B^;
     * Rayleigh damping beta_i K_i lam_i' on the modal rates */
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        double rel = zd[L->zo];
        if (i > 0) {
            const flx_link *P = &c->link[i - 1];
            const double *pp = p + P->po;
            rel -= zd[P->zo];
            for (int j = 0; j < P->n; ++j)
                rel -= pp[P->idphiL + j] * zd[P->zo + 1 + j];
            const double t = pl[L->icj] * rel;
            FD[L->zo] += t;
            FD[P->zo] -= t;
            for (int j = 0; j < P->n; ++j)
                FD[P->zo + 1 + j] -= pp[P->idphiL + j] * t;
        } else {
            FD[L->zo] += pl[L->icj] * rel;
        }
        for (int j = 0; j < L->n; ++j) {
            double s = 0.0;
            for (int k = 0; k < L->n; ++k)
                s += flx_K(L, pl, j, k) * zd[L->zo + 1 + k];
            FD[L->zo + 1 + j] += pl[L->ibeta] * s;
        }
    }
}

/* z = P q (also the rates): th_abs_i = sum_{k<=i} theta_k + sum_{k<i} phi'_k(L) lam_k */
static void flx_z_of_q(const flx_chain *c, const double *p, const double *q, double *z)
{
    double acc = 0.0;
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        acc += q[i];
        z[L->zo] = acc;
        for (int j = 0; j < L->n; ++j) {
            z[L->zo + 1 + j] = q[L->lo + j];
            acc += pl[L->idphiL + j] * q[L->lo + j];
        }
    }
}

/* out = P' y (y in Z_D order with stride ys, out in q order with stride os) */
static void flx_Pt(const flx_chain *c, const double *p, const double *y, int ys, double *out, int os)
{
    double S = 0.0;  /* sum of y over the th rows of the links after the current one */
    for (int i = c->r - 1; i >= 0; --i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        for (int j = 0; j < L->n; ++j)
            out[(L->lo + j) * os] = y[(L->zo + 1 + j) * ys] + pl[L->idphiL + j] * S;
        S += y[L->zo * ys];
        out[i * os] = S;
    }
}

/* M = P' M^ P, both full row-major nq x nq: P' on the rows as suffix sums of whole rows (contiguous),
 * then P' on each row of the result (= P on the columns) */
static void flx_PtMP(const flx_chain *c, const double *p, const double *MD, double *M)
{
    const int nq = c->nq;
    double W[FLX_NQMAX * FLX_NQMAX];  /* P' M^: q rows, Z_D columns */
    double S[FLX_NQMAX];              /* the sum of the th rows of the links after the current one */
    for (int k = 0; k < nq; ++k)
        S[k] = 0.0;
    for (int i = c->r - 1; i >= 0; --i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        for (int j = 0; j < L->n; ++j) {
            const double s = pl[L->idphiL + j];
            const double *src = MD + (L->zo + 1 + j) * nq;
            double *dst = W + (L->lo + j) * nq;
            for (int k = 0; k < nq; ++k)
                dst[k] = src[k] + s * S[k];
        }
        const double *th = MD + L->zo * nq;
        double *dst = W + i * nq;
        for (int k = 0; k < nq; ++k)
            dst[k] = S[k] += th[k];
    }
    for (int row = 0; row < nq; ++row)
        flx_Pt(c, p, W + row * nq, 1, M + row * nq, 1);
}

/* M (relative, full) and F from q, qd; either may be NULL */
static void flx_relative(const flx_chain *c, const double *q, const double *qd, const double *p, double *M, double *F)
{
    double z[FLX_NQMAX], zd[FLX_NQMAX], MD[FLX_NQMAX * FLX_NQMAX], FD[FLX_NQMAX];
    flx_z_of_q(c, p, q, z);
    if (qd)
        flx_z_of_q(c, p, qd, zd);
    else
        for (int k = 0; k < c->nq; ++k)
            zd[k] = 0.0;
    flx_assemble(c, z, zd, p, M ? MD : 0, F ? FD : 0, 0, 0, 0);
    if (M)
        flx_PtMP(c, p, MD, M);
    if (F)
        flx_Pt(c, p, FD, 1, F, 1);
}

/* K^ (= K in relative coordinates: K acts on Lambda only), full row-major */
static void flx_stiffness(const flx_chain *c, const double *p, int relative, double *K)
{
    const int nq = c->nq;
    for (int k = 0; k < nq * nq; ++k)
        K[k] = 0.0;
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        const int o = relative ? L->lo : L->zo + 1;
        for (int j = 0; j < L->n; ++j)
            for (int k = 0; k < L->n; ++k)
                K[(o + j) * nq + o + k] = flx_K(L, p + L->po, j, k);
    }
}

/* B^ (absolute: joint i turns link i against the tangent at link i-1's tip), row-major nq x r */
static void flx_abs_input(const flx_chain *c, const double *p, double *B)
{
    const int nq = c->nq, r = c->r;
    for (int k = 0; k < nq * r; ++k)
        B[k] = 0.0;
    for (int i = 0; i < r; ++i) {
        const flx_link *L = &c->link[i];
        B[L->zo * r + i] = 1.0;
        if (i + 1 < r) {
            B[L->zo * r + i + 1] = -1.0;
            for (int j = 0; j < L->n; ++j)
                B[(L->zo + 1 + j) * r + i + 1] = -p[L->po + L->idphiL + j];
        }
    }
}

/* q'' = M^-1 b: M (lower triangle) and b = B u - F - K q in relative coordinates */
static void flx_terms(const flx_chain *c, const double *q, const double *qd, const double *u, const double *p,
                      double *M, double *b)
{
    flx_relative(c, q, qd, p, M, b);
    for (int k = 0; k < c->nq; ++k)
        b[k] = -b[k];
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        b[i] += u[i];
        for (int j = 0; j < L->n; ++j)
            for (int k = 0; k < L->n; ++k)
                b[L->lo + j] -= flx_K(L, p + L->po, j, k) * q[L->lo + k];
    }
}

/* M^ z'' = b: M^ and b = B^ u - F^ - K^ z in absolute coordinates */
static void flx_abs_terms(const flx_chain *c, const double *z, const double *zd, const double *u, const double *p,
                          double *M, double *b)
{
    flx_assemble(c, z, zd, p, M, b, 0, 0, 0);
    for (int k = 0; k < c->nq; ++k)
        b[k] = -b[k];
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        b[L->zo] += u[i];
        if (i + 1 < c->r) {
            b[L->zo] -= u[i + 1];
            for (int j = 0; j < L->n; ++j)
                b[L->zo + 1 + j] -= p[L->po + L->idphiL + j] * u[i + 1];
        }
        for (int j = 0; j < L->n; ++j)
            for (int k = 0; k < L->n; ++k)
                b[L->zo + 1 + j] -= flx_K(L, p + L->po, j, k) * z[L->zo + 1 + k];
    }
}

/* T + V: the kinetic energy q'' M q' / 2 (= Z_D'' M^ Z_D' / 2) and the potential */
static double flx_energy(const flx_chain *c, const double *q, const double *qd, const double *p)
{
    const int nq = c->nq;
    double z[FLX_NQMAX], zd[FLX_NQMAX], MD[FLX_NQMAX * FLX_NQMAX], V;
    flx_z_of_q(c, p, q, z);
    flx_z_of_q(c, p, qd, zd);
    flx_assemble(c, z, zd, p, MD, 0, 0, 0, &V);
    double T = 0.0;
    for (int i = 0; i < nq; ++i)
        for (int j = 0; j < nq; ++j)
            T += zd[i] * MD[i * nq + j] * zd[j];
    return T / 2.0 + V;
}

/* the link tips [x_1, y_1, ...] and their velocities (either may be NULL) */
static void flx_tips(const flx_chain *c, const double *q, const double *qd, const double *p, double *tips, double *tipv)
{
    double z[FLX_NQMAX], zd[FLX_NQMAX];
    flx_z_of_q(c, p, q, z);
    if (qd)
        flx_z_of_q(c, p, qd, zd);
    else
        for (int k = 0; k < c->nq; ++k)
            zd[k] = 0.0;
    flx_assemble(c, z, zd, p, 0, 0, tips, tipv, 0);
}

/* the rigid arm's end effector at the same joint angles */
static void flx_shadow(const flx_chain *c, const double *q, const double *p, double *out)
{
    double psi = 0.0;
    out[0] = out[1] = 0.0;
    for (int i = 0; i < c->r; ++i) {
        const double Li = p[c->link[i].po + c->link[i].iL];
        psi += q[i];
        out[0] += Li * cos(psi);
        out[1] += Li * sin(psi);
    }
}

/* chord angles r_i = theta_i + sum_j phiL_ij lam_ij / L_i + sum_j (phi'_{i-1,j}(L) - phiL_{i-1,j} / L_{i-1}) lam_{i-1,j} */
static void flx_chord(const flx_chain *c, const double *q, const double *p, double *out)
{
    for (int i = 0; i < c->r; ++i) {
        const flx_link *L = &c->link[i];
        const double *pl = p + L->po;
        double s = q[i];
        for (int j = 0; j < L->n; ++j)
            s += pl[L->iphiL + j] * q[L->lo + j] / pl[L->iL];
        if (i > 0) {
            const flx_link *P = &c->link[i - 1];
            const double *pp = p + P->po;
            for (int j = 0; j < P->n; ++j)
                s += (pp[P->idphiL + j] - pp[P->iphiL + j] / pp[P->iL]) * q[P->lo + j];
        }
        out[i] = s;
    }
}
