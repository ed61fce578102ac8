"""The closed loop as first written: the reference graph the production loop
(``flexlink.runtime.control.imc.build_closed_loop``, its lean graph and C driver) is checked against
(tests/test_loop_speed.py, tests/test_loop_lean.py) and timed against (bench/run.py).

Everything per entry and in general form: the path with a division by ``T^k`` per entry, the
controller terms with ``casadi.inv`` and one derivative sweep per argument, the first joint angle
kept, the observer's matrix assembled before it multiplies, ``casadi.solve`` for the plant, RK4 folded
over one output sample and called once per sample.  The same mathematics as the production loop,
another order of operations: nothing here runs in a scenario.
"""

import numpy as np


def first_path_sx(ca, t, path):
    """``r x 5`` SX matrix of r_d and its derivatives 1..4 at ``t`` (held after the duration), as first
    written: ``u`` and the polynomial per entry, the scale a division by ``T^k``."""
    c = path.c
    cols = []
    for k in range(5):
        ck = np.polynomial.polynomial.polyder(c, k) if k else c
        col = []
        for i in range(path.x1.size):
            T = float(path.T[i])
            u = ca.fmin(ca.fmax(t / T, 0.0), 1.0)
            s = 0
            for coef in ck[::-1]:
                s = s * u + float(coef)
            val = float(path.x1[i] - path.x0[i]) * s / T**k
            val = val + float(path.x0[i]) if k == 0 else ca.if_else(t > T, 0.0, val)
            col.append(val)
        cols.append(ca.vertcat(*col))
    return ca.horzcat(*cols)


def first_closed_loop(arm, spec, des, model_name):
    """``(rhs, nx)``: the SX right-hand side ``rhs(X, t, p, noise) -> X'`` of the closed loop as first
    written, ``p`` laid out as ``build_closed_loop(..., design_input=True)``'s (the controller's arm
    parameters, ``design_vector(des)``, the simulated plant's parameters)."""
    import casadi as ca

    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.control.imc import _design_symbols, _interp, design_vector
    from flexlink.runtime.control.manifold import controller_terms, linearized_model

    fns = casadi_functions(model_name)
    r, nq = arm.r, arm.nq
    nL = nq - r
    linear = arm.model == "linear"
    terms = controller_terms(fns, r, nq, linear=linear, invariant_first_angle=False, spd=False, fused=False)
    Mf, Ff = linearized_model(fns, nq) if linear else (fns["mass_matrix"], fns["bias"])
    nx = 2 * nq + 2 * nL
    X, t = ca.SX.sym("X", nx), ca.SX.sym("t")
    n_par = fns["mass_matrix"].size1_in(2)
    n_d = design_vector(des).size
    p = ca.SX.sym("p", 2 * n_par + n_d)
    mu, Kc_tab, Ko_tab = _design_symbols(ca, p[n_par : n_par + n_d], len(des.grid), r, nL)
    sqrt_mu = ca.sqrt(mu)
    p_arm, p_plant = p[:n_par], p[n_par + n_d :]
    noise = ca.SX.sym("noise", 2 * r + nL)
    q, qd, zh = X[:nq], X[nq : 2 * nq], X[2 * nq :]
    th, dth, lam = q[:r] + noise[:r], qd[:r] + noise[r : 2 * r], q[r:] + noise[2 * r :]
    rd = first_path_sx(ca, t, spec.path)
    T = terms(theta=th, dtheta=dth, Lambda=lam, rd=rd, p=p_arm, KP=spec.KP, KD=spec.KD, mu=mu)
    eps2 = 1.0 / mu
    if spec.kind == "imc":
        tau_s, h1 = T["tau0"] + eps2 * T["tau2"], T["h10"] + eps2 * T["h12"]
    else:
        tau_s, h1 = T["tau0"], T["h10"]
    y = lam / eps2 - h1
    sched = th[spec.schedule_joint]
    Kc = ca.SX(_interp(ca, sched, des.grid, Kc_tab))
    Ko = ca.SX(_interp(ca, sched, des.grid, Ko_tab))
    Az, Bz = T["Az"], T["Bz"]
    Bz_used = ca.horzcat(*[Bz[:, j] if j in spec.actuators else ca.SX.zeros(2 * nL, 1) for j in range(r)])
    Cz = ca.horzcat(ca.SX.eye(nL), ca.SX.zeros(nL, nL))
    tau = tau_s - Kc @ zh
    if spec.saturation is not None:
        tau = ca.fmin(ca.fmax(tau, -spec.saturation), spec.saturation)
    zh_dot = ((Az - Bz_used @ Kc - Ko @ Cz) @ zh + Ko @ y) * sqrt_mu
    K = fns["stiffness"](ca.SX.zeros(nq), ca.SX.zeros(nq), p_plant)
    Bq = fns["input_matrix"](ca.SX.zeros(nq), ca.SX.zeros(nq), p_plant)
    qdd = ca.solve(Mf(q, qd, p_plant), Bq @ tau - Ff(q, qd, p_plant) - K @ q)
    return ca.Function("rhs", [X, t, p, noise], [ca.vertcat(qd, qdd, zh_dot)]), nx


def rk4_chunk(rhs, nx, steps, dt, name):
    """``chunk(Xt, p, N) -> Xt`` advancing ``[X; t]`` by ``steps`` RK4 steps of ``dt`` (CasADi fold);
    column ``k`` of ``N`` is the measurement noise held over step ``k``."""
    import casadi as ca

    nn = rhs.size1_in(3)
    Xt, p, w = ca.SX.sym("Xt", nx + 1), ca.SX.sym("p", rhs.size1_in(2)), ca.SX.sym("w", nn)
    X, t = Xt[:nx], Xt[nx]
    k1 = rhs(X, t, p, w)
    k2 = rhs(X + dt / 2 * k1, t + dt / 2, p, w)
    k3 = rhs(X + dt / 2 * k2, t + dt / 2, p, w)
    k4 = rhs(X + dt * k3, t + dt, p, w)
    step = ca.Function(f"{name}_step", [Xt, p, w], [ca.vertcat(X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt)])
    # fold maps its non-accumulated inputs over one column per step: repeat p explicitly (MX), so the
    # generated C loops over the step function instead of unrolling it
    fold = step.fold(steps)
    Xm, pm, Wm = ca.MX.sym("Xt", nx + 1), ca.MX.sym("p", rhs.size1_in(2)), ca.MX.sym("N", nn, steps)
    return ca.Function(name, [Xm, pm, Wm], [fold(Xm, ca.repmat(pm, 1, steps), Wm)])
