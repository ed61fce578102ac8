
# ---------------------------------------------------------------------------------------------------
# The recursive path (assembly "recursive"): the forward dynamics by the articulated-body recursion, on
# CasADi SX (or plain floats), the same algorithm as templates/c/aba_chain.c (docs/recursive.md).
# Appended verbatim to the scalable path's module; FORWARD replaces the dense solve of TERMS.
# ---------------------------------------------------------------------------------------------------
from casadi import sqrt as _sqrt  # noqa: E402


def _aba(c, q, qd, u, p):
    """q'' (a list, q order) by the backward sweep of 2 x 2 articulated inertias and the forward sweep."""
    r = c["r"]
    g = p[c["ig"]]
    links = c["links"]
    z, zd = _z_of_q(c, p, q), _z_of_q(c, p, qd)
    Q = [0] * c["nq"]
    for L in links:
        pl = _slice(p, L)
        for j in range(L["n"]):
            s = 0
            for k in range(L["n"]):
                s = s + _K(L, pl, j, k) * (z[L["zo"] + 1 + k] + pl[L["ibeta"]] * zd[L["zo"] + 1 + k])
            Q[L["zo"] + 1 + j] = -s
    for i, L in enumerate(links):
        t = u[i] - p[L["po"] + L["icj"]] * qd[i]
        Q[L["zo"]] = Q[L["zo"]] + t
        if i > 0:
            P = links[i - 1]
            Q[P["zo"]] = Q[P["zo"]] - t
            for j in range(P["n"]):
                Q[P["zo"] + 1 + j] = Q[P["zo"] + 1 + j] - p[P["po"] + P["idphiL"] + j] * t
    Ms, hs, Js, As = [], [], [], []
    vb = [0, 0]
    for i, L in enumerate(links):
        pl = _slice(p, L)
        no = 1 + L["n"]
        x = [z[L["zo"] + k] for k in range(no)]
        xd = [zd[L["zo"] + k] for k in range(no)]
        Mi, hi = L["body"](pl, g, x, [vb[0], vb[1], *xd])
        Ms.append(Mi)
        hs.append(hi)
        if i + 1 < r:
            _, J, a = L["tip"](pl, x, xd)
            Js.append(J)
            As.append(a)
            for k in range(no):
                vb[0] = vb[0] + J[k] * xd[k]
                vb[1] = vb[1] + J[no + k] * xd[k]
    A, beta = [0, 0, 0, 0], [0, 0]
    Y = [None] * r
    for i in range(r - 1, -1, -1):
        L = links[i]
        no, nb = 1 + L["n"], 3 + L["n"]
        M, h = Ms[i], hs[i]
        Nbb = [M[0], M[1], M[nb], M[nb + 1]]
        cb = [-h[0], -h[1]]
        Nbx = [[M[2 + k] for k in range(no)], [M[nb + 2 + k] for k in range(no)]]
        cx = [Q[L["zo"] + k] - h[2 + k] for k in range(no)]
        Nxx = [[M[(2 + k) * nb + 2 + m] for m in range(no)] for k in range(no)]
        if i + 1 < r:
            J, a = Js[i], As[i]
            w0 = A[0] * a[0] + A[1] * a[1] + beta[0]
            w1 = A[2] * a[0] + A[3] * a[1] + beta[1]
            AJ = [[A[0] * J[k] + A[1] * J[no + k] for k in range(no)],
                  [A[2] * J[k] + A[3] * J[no + k] for k in range(no)]]
            Nbb = [Nbb[k] + A[k] for k in range(4)]
            cb = [cb[0] - w0, cb[1] - w1]
            for k in range(no):
                Nbx[0][k] = Nbx[0][k] + AJ[0][k]
                Nbx[1][k] = Nbx[1][k] + AJ[1][k]
                cx[k] = cx[k] - (J[k] * w0 + J[no + k] * w1)
                for m in range(no):
                    Nxx[k][m] = Nxx[k][m] + J[k] * AJ[0][m] + J[no + k] * AJ[1][m]
        Lc = [[0] * no for _ in range(no)]
        for j in range(no):
            d = Nxx[j][j]
            for k in range(j):
                d = d - Lc[j][k] * Lc[j][k]
            d = _sqrt(d)
            Lc[j][j] = d
            for m in range(j + 1, no):
                s = Nxx[m][j]
                for k in range(j):
                    s = s - Lc[m][k] * Lc[j][k]
                Lc[m][j] = s / d
        Yi = [[Nbx[0][k], Nbx[1][k], cx[k]] for k in range(no)]
        for k in range(no):
            for m in range(3):
                s = Yi[k][m]
                for t in range(k):
                    s = s - Lc[k][t] * Yi[t][m]
                Yi[k][m] = s / Lc[k][k]
        for k in range(no - 1, -1, -1):
            for m in range(3):
                s = Yi[k][m]
                for t in range(k + 1, no):
                    s = s - Lc[t][k] * Yi[t][m]
                Yi[k][m] = s / Lc[k][k]
        Y[i] = Yi
        if i == 0:
            break
        A = [Nbb[0] - sum(Nbx[0][k] * Yi[k][0] for k in range(no)),
             Nbb[1] - sum(Nbx[0][k] * Yi[k][1] for k in range(no)),
             Nbb[2] - sum(Nbx[1][k] * Yi[k][0] for k in range(no)),
             Nbb[3] - sum(Nbx[1][k] * Yi[k][1] for k in range(no))]
        beta = [sum(Nbx[0][k] * Yi[k][2] for k in range(no)) - cb[0],
                sum(Nbx[1][k] * Yi[k][2] for k in range(no)) - cb[1]]
    zdd = [0] * c["nq"]
    bdd = [0, 0]
    for i, L in enumerate(links):
        no = 1 + L["n"]
        Yi = Y[i]
        for k in range(no):
            zdd[L["zo"] + k] = Yi[k][2] - Yi[k][0] * bdd[0] - Yi[k][1] * bdd[1]
        if i + 1 < r:
            J, a = Js[i], As[i]
            bdd = [bdd[0] + a[0] + sum(J[k] * zdd[L["zo"] + k] for k in range(no)),
                   bdd[1] + a[1] + sum(J[no + k] * zdd[L["zo"] + k] for k in range(no))]
    qdd = [0] * c["nq"]
    for i, L in enumerate(links):
        s = zdd[L["zo"]]
        if i > 0:
            P = links[i - 1]
            s = s - zdd[P["zo"]]
            for j in range(P["n"]):
                s = s - p[P["po"] + P["idphiL"] + j] * zdd[P["zo"] + 1 + j]
        qdd[i] = s
        for j in range(L["n"]):
            qdd[L["lo"] + j] = zdd[L["zo"] + 1 + j]
    return qdd


def _recursive_forward_dynamics(q, qd, u, p):
    return _aba(CHAIN, q, qd, u, p)


FORWARD = {"forward_dynamics": _recursive_forward_dynamics}


def _rnea(c, q, qd, qdd, p):
    """M q'' + F (K q left out; a list, q order) by the recursive Newton-Euler sweeps, the same algorithm
    as flx_rnea in templates/c/aba_chain.c (docs/recursive.md)."""
    r = c["r"]
    g = p[c["ig"]]
    links = c["links"]
    z, zd, zdd = _z_of_q(c, p, q), _z_of_q(c, p, qd), _z_of_q(c, p, qdd)
    gs, Js = [], []
    vb, bdd = [0, 0], [0, 0]
    for i, L in enumerate(links):
        pl = _slice(p, L)
        no, nb = 1 + L["n"], 3 + L["n"]
        x = [z[L["zo"] + k] for k in range(no)]
        xd = [zd[L["zo"] + k] for k in range(no)]
        xdd = [zdd[L["zo"] + k] for k in range(no)]
        M, h = L["body"](pl, g, x, [vb[0], vb[1], *xd])
        w = [bdd[0], bdd[1], *xdd]
        gs.append([h[k] + sum(M[k * nb + m] * w[m] for m in range(nb)) for k in range(nb)])
        if i + 1 < r:
            _, J, a = L["tip"](pl, x, xd)
            Js.append(J)
            vb = [vb[0] + sum(J[k] * xd[k] for k in range(no)), vb[1] + sum(J[no + k] * xd[k] for k in range(no))]
            bdd = [bdd[0] + a[0] + sum(J[k] * xdd[k] for k in range(no)),
                   bdd[1] + a[1] + sum(J[no + k] * xdd[k] for k in range(no))]
    Qz = [0] * c["nq"]
    f = [0, 0]
    for i in range(r - 1, -1, -1):
        L = links[i]
        no = 1 + L["n"]
        for k in range(no):
            s = gs[i][2 + k]
            if i + 1 < r:
                s = s + Js[i][k] * f[0] + Js[i][no + k] * f[1]
            Qz[L["zo"] + k] = s
        f = [f[0] + gs[i][0], f[1] + gs[i][1]]
    out = _Pt(c, p, Qz)
    for i, L in enumerate(links):
        pl = _slice(p, L)
        out[i] = out[i] + pl[L["icj"]] * qd[i]
        for j in range(L["n"]):
            s = 0
            for k in range(L["n"]):
                s = s + _K(L, pl, j, k) * qd[L["lo"] + k]
            out[L["lo"] + j] = out[L["lo"] + j] + pl[L["ibeta"]] * s
    return out


def _recursive_inverse_dynamics(q, qd, qdd, p):
    return _rnea(CHAIN, q, qd, qdd, p)


INVERSE = {"inverse_dynamics": _recursive_inverse_dynamics}
