
# ---------------------------------------------------------------------------------------------------
# The scalable path's chain assembly, for CasADi SX (or plain floats): the same algorithm as the C of
# templates/c/noc_chain.c, written once, included verbatim into every scalable-path CasADi module.
# The including module defines LINKS, RIGID_LINKS (one dict per link: n, po, zo, lo, iL, iphiL,
# idphiL, iK, icj, ibeta, np and its kernels body, tip, pot), CHAIN and RIGID ({r, nq, ig, links}).
# ---------------------------------------------------------------------------------------------------

def _K(L, pl, j, k):
    if j > k:
        j, k = k, j
    return pl[L["iK"] + j * L["n"] - j * (j - 1) // 2 + (k - j)]


def _slice(p, L):
    return [p[L["po"] + k] for k in range(L["np"])]


def _assemble(c, z, zd, p, want_M=True, want_F=True, want_tips=False, want_V=False):
    """M^ (nq x nq nested lists), F^ (with damping), tips, tip velocities and potential, absolute."""
    nq, r = c["nq"], c["r"]
    g = p[c["ig"]]
    MD = [[0] * nq for _ in range(nq)] if want_M else None
    FD = [0] * nq if want_F else None
    A = [[0] * nq, [0] * nq]
    owner = [0] * nq
    base, vb, ab = [0, 0], [0, 0], [0, 0]
    Sbb, Sf = [], []
    tips, tipv, V = [], [], 0
    for i, L in enumerate(c["links"]):
        pl = _slice(p, L)
        n, zo = L["n"], L["zo"]
        nb, no = 3 + n, 1 + n
        x = [z[zo + k] for k in range(no)]
        xd = [zd[zo + k] for k in range(no)]
        for k in range(no):
            owner[zo + k] = i
        if want_M or want_F:
            Mi, hi = L["body"](pl, g, x, [vb[0], vb[1], *xd])
            Sbb.append([Mi[0], Mi[1], Mi[nb], Mi[nb + 1]])
        if want_M:
            for a in range(no):
                for b in range(no):
                    MD[zo + a][zo + b] += Mi[(2 + a) * nb + 2 + b]
            for cc in range(zo):
                for s in range(no):
                    w = A[0][cc] * Mi[2 + s] + A[1][cc] * Mi[nb + 2 + s]
                    MD[cc][zo + s] += w
                    MD[zo + s][cc] += w
        if want_F:
            f = [hi[k] + Mi[k * nb] * ab[0] + Mi[k * nb + 1] * ab[1] for k in range(nb)]
            Sf.append([f[0], f[1]])
            for s in range(no):
                FD[zo + s] += f[2 + s]
        if want_V:
            V += L["pot"](pl, g, list(base), x)[0]
        o, J, a = L["tip"](pl, x, xd)
        for k in range(no):
            A[0][zo + k], A[1][zo + k] = J[k], J[no + k]
            vb[0] += J[k] * xd[k]
            vb[1] += J[no + k] * xd[k]
        ab = [ab[0] + a[0], ab[1] + a[1]]
        base = [base[0] + o[0], base[1] + o[1]]
        tips += base
        tipv += vb
    last = c["links"][-1]["zo"]
    if want_M or want_F:
        Sbb.append([0, 0, 0, 0])
        Sf.append([0, 0])
        for i in range(r - 1, -1, -1):
            Sbb[i] = [Sbb[i][k] + Sbb[i + 1][k] for k in range(4)]
            if want_F:
                Sf[i] = [Sf[i][k] + Sf[i + 1][k] for k in range(2)]
    if want_M:
        for cc in range(last):
            S = Sbb[owner[cc] + 1]
            w0 = A[0][cc] * S[0] + A[1][cc] * S[2]
            w1 = A[0][cc] * S[1] + A[1][cc] * S[3]
            for d in range(cc):
                w = w0 * A[0][d] + w1 * A[1][d]
                MD[cc][d] += w
                MD[d][cc] += w
            MD[cc][cc] += w0 * A[0][cc] + w1 * A[1][cc]
    if want_F:
        for cc in range(last):
            S = Sf[owner[cc] + 1]
            FD[cc] += A[0][cc] * S[0] + A[1][cc] * S[1]
        links = c["links"]
        for i, L in enumerate(links):
            pl = _slice(p, L)
            rel = zd[L["zo"]]
            if i > 0:
                P = links[i - 1]
                pp = _slice(p, P)
                rel = rel - zd[P["zo"]]
                for j in range(P["n"]):
                    rel = rel - pp[P["idphiL"] + j] * zd[P["zo"] + 1 + j]
                t = pl[L["icj"]] * rel
                FD[L["zo"]] += t
                FD[P["zo"]] -= t
                for j in range(P["n"]):
                    FD[P["zo"] + 1 + j] -= pp[P["idphiL"] + j] * t
            else:
                FD[L["zo"]] += pl[L["icj"]] * rel
            for j in range(L["n"]):
                s = 0
                for k in range(L["n"]):
                    s += _K(L, pl, j, k) * zd[L["zo"] + 1 + k]
                FD[L["zo"] + 1 + j] += pl[L["ibeta"]] * s
    return MD, FD, tips, tipv, V


def _z_of_q(c, p, q):
    z, acc = [0] * c["nq"], 0
    for i, L in enumerate(c["links"]):
        acc = acc + q[i]
        z[L["zo"]] = acc
        for j in range(L["n"]):
            z[L["zo"] + 1 + j] = q[L["lo"] + j]
            acc = acc + p[L["po"] + L["idphiL"] + j] * q[L["lo"] + j]
    return z


def _Pt(c, p, y):
    """P' y: a Z_D-ordered vector to q order."""
    out, S = [0] * c["nq"], 0
    for i in range(c["r"] - 1, -1, -1):
        L = c["links"][i]
        for j in range(L["n"]):
            out[L["lo"] + j] = y[L["zo"] + 1 + j] + p[L["po"] + L["idphiL"] + j] * S
        S = S + y[L["zo"]]
        out[i] = S
    return out


def _PtMP(c, p, MD):
    nq = c["nq"]
    cols = [_Pt(c, p, [MD[k][col] for k in range(nq)]) for col in range(nq)]  # P' M^, by columns
    W = [[cols[col][row] for col in range(nq)] for row in range(nq)]
    return [_Pt(c, p, W[row]) for row in range(nq)]


def _flat(M):
    return [e for row in M for e in row]


def _relative(c, q, qd, p, want_M=True, want_F=True):
    z, zd = _z_of_q(c, p, q), _z_of_q(c, p, qd)
    MD, FD, _, _, _ = _assemble(c, z, zd, p, want_M, want_F)
    return (_PtMP(c, p, MD) if want_M else None), (_Pt(c, p, FD) if want_F else None)


def _stiffness_of(c, p, relative):
    nq = c["nq"]
    K = [[0] * nq for _ in range(nq)]
    for L in c["links"]:
        o = L["lo"] if relative else L["zo"] + 1
        pl = _slice(p, L)
        for j in range(L["n"]):
            for k in range(L["n"]):
                K[o + j][o + k] = _K(L, pl, j, k)
    return K


def _abs_input_of(c, p):
    nq, r = c["nq"], c["r"]
    B = [[0] * r for _ in range(nq)]
    for i, L in enumerate(c["links"]):
        B[L["zo"]][i] = 1
        if i + 1 < r:
            B[L["zo"]][i + 1] = -1
            for j in range(L["n"]):
                B[L["zo"] + 1 + j][i + 1] = -p[L["po"] + L["idphiL"] + j]
    return B


def _mass_matrix(q, qd, p):
    return _flat(_relative(CHAIN, q, [0] * CHAIN["nq"], p, True, False)[0])


def _bias(q, qd, p):
    return _relative(CHAIN, q, qd, p, False, True)[1]


def _stiffness(q, qd, p):
    return _flat(_stiffness_of(CHAIN, p, True))


def _input_matrix(q, qd, p):
    return [1 if (k // NU == k % NU) else 0 for k in range(NQ * NU)]


def _terms(q, qd, u, p):
    M, F = _relative(CHAIN, q, qd, p)
    K = _stiffness_of(CHAIN, p, True)
    b = [-F[k] - sum(K[k][j] * q[j] for j in range(NQ) if not isinstance(K[k][j], int) or K[k][j])
         for k in range(NQ)]
    for i in range(NU):
        b[i] = b[i] + u[i]
    return _flat(M), b


def _energy(q, qd, p):
    z, zd = _z_of_q(CHAIN, p, q), _z_of_q(CHAIN, p, qd)
    MD, _, _, _, V = _assemble(CHAIN, z, zd, p, True, False, want_V=True)
    T = 0
    for i in range(NQ):
        for j in range(NQ):
            T = T + zd[i] * MD[i][j] * zd[j]
    return [T / 2 + V]


def _tips_and_velocities(q, qd, p):
    z, zd = _z_of_q(CHAIN, p, q), _z_of_q(CHAIN, p, qd)
    _, _, tips, tipv, _ = _assemble(CHAIN, z, zd, p, False, False, want_tips=True)
    return tips, tipv


def _tips(q, qd, p):
    return _tips_and_velocities(q, [0] * NQ, p)[0]


def _tip_velocities(q, qd, p):
    return _tips_and_velocities(q, qd, p)[1]


def _end_effector(q, qd, p):
    tips, tipv = _tips_and_velocities(q, qd, p)
    return [tips[-2], tips[-1], tipv[-2], tipv[-1]]


def _shadow(q, qd, p):
    x, y, psi = 0, 0, 0
    for i, L in enumerate(CHAIN["links"]):
        Li = p[L["po"] + L["iL"]]
        psi = psi + q[i]
        x, y = x + Li * cos(psi), y + Li * sin(psi)
    return [x, y]


def _chord(q, qd, p):
    out = []
    links = CHAIN["links"]
    for i, L in enumerate(links):
        pl = _slice(p, L)
        s = q[i]
        for j in range(L["n"]):
            s = s + pl[L["iphiL"] + j] * q[L["lo"] + j] / pl[L["iL"]]
        if i > 0:
            P = links[i - 1]
            pp = _slice(p, P)
            for j in range(P["n"]):
                s = s + (pp[P["idphiL"] + j] - pp[P["iphiL"] + j] / pp[P["iL"]]) * q[P["lo"] + j]
        out.append(s)
    return out


def _abs_mass_matrix(z, zd, p):
    return _flat(_assemble(CHAIN, z, [0] * NQ, p, True, False)[0])


def _abs_bias(z, zd, p):
    return _assemble(CHAIN, z, zd, p, False, True)[1]


def _abs_stiffness(z, zd, p):
    return _flat(_stiffness_of(CHAIN, p, False))


def _abs_input_matrix(z, zd, p):
    return _flat(_abs_input_of(CHAIN, p))


def _abs_terms(z, zd, u, p):
    MD, FD, _, _, _ = _assemble(CHAIN, z, zd, p)
    K, B = _stiffness_of(CHAIN, p, False), _abs_input_of(CHAIN, p)
    b = []
    for k in range(NQ):
        s = -FD[k]
        for j in range(NQ):
            if not isinstance(K[k][j], int) or K[k][j]:
                s = s - K[k][j] * z[j]
        for i in range(NU):
            if not isinstance(B[k][i], int) or B[k][i]:
                s = s + B[k][i] * u[i]
        b.append(s)
    return _flat(MD), b


def _rigid_terms(q, qd, p):
    M, F = _relative(RIGID, q, qd, p)
    return _flat(M), F


BATCH = {"mass_matrix": (_mass_matrix, NQ * NQ), "bias": (_bias, NQ), "stiffness": (_stiffness, NQ * NQ),
         "input_matrix": (_input_matrix, NQ * NU), "energy": (_energy, 1), "tips": (_tips, 2 * NU),
         "tip_velocities": (_tip_velocities, 2 * NU), "end_effector": (_end_effector, 4),
         "shadow": (_shadow, 2), "chord": (_chord, NU), "abs_mass_matrix": (_abs_mass_matrix, NQ * NQ),
         "abs_bias": (_abs_bias, NQ), "abs_stiffness": (_abs_stiffness, NQ * NQ),
         "abs_input_matrix": (_abs_input_matrix, NQ * NU)}
TERMS = {"forward_dynamics": _terms, "abs_forward_dynamics": _abs_terms}
RIGID_TERMS = _rigid_terms
