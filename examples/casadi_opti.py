"""Optimal rest-to-rest motion of a flexible link with CasADi's Opti and the exported model.

    python examples/casadi_opti.py

The generated model's CasADi functions (``flexlink.casadi_functions``) take the state, the torque
and the arm's parameter vector, so an optimizer sees the exact equations the simulator uses. Here:
turn one aluminium link by 0.5 rad in 1.2 s and arrive at rest (no residual vibration), with the
least torque effort, by direct multiple shooting (RK4, piecewise-constant torque) and IPOPT. The
optimized torque is then replayed on the arm with scipy's solve_ivp as an independent check.
"""
import json

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

import flexlink

E, rho, b, h = 70e9, 2700.0, 0.03, 0.004            # aluminium strip, bending across its thickness
arm = flexlink.Arm([flexlink.Link(length=0.8, mass_per_length=rho * b * h, EI=E * b * h**3 / 12, modes=2,
                                  tip_mass=0.1, tip_inertia=1e-5)], hub_inertia=2e-3)
nq, nx = arm.nq, 2 * arm.nq
p = flexlink.parameter_vector(arm)
xdot = flexlink.casadi_functions(arm)["state_derivative"]   # (x, u, p) -> x'; model "r1_n2"

# 60 intervals of 20 ms, 20 RK4 substeps each: h = 1 ms against the fastest mode's 245 rad/s
# (omega h = 0.25: RK4's phase error stays below 1e-5 per step)
T, N, sub = 1.2, 60, 20
dt = T / N
theta_f = 0.5
x_goal = np.zeros(nx)
x_goal[0] = theta_f


def rk4_interval():
    """One shooting interval as a single CasADi Function (the substeps are built once)."""
    x0, u = ca.MX.sym("x", nx), ca.MX.sym("u", arm.r)
    x, hh = x0, dt / sub
    for _ in range(sub):
        k1 = xdot(x, u, p)
        k2 = xdot(x + hh / 2 * k1, u, p)
        k3 = xdot(x + hh / 2 * k2, u, p)
        k4 = xdot(x + hh * k3, u, p)
        x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("interval", [x0, u], [x])


step = rk4_interval()


opti = ca.Opti()
X = opti.variable(nx, N + 1)
U = opti.variable(arm.r, N)
opti.minimize(dt * ca.sumsqr(U))
opti.subject_to(X[:, 0] == 0)
opti.subject_to(X[:, N] == x_goal)
for k in range(N):
    opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k]))
opti.set_initial(X, np.outer(x_goal, np.linspace(0, 1, N + 1)))
opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
sol = opti.solve()
u_opt = np.atleast_2d(sol.value(U)).reshape(arm.r, N)

# replay: the nonlinear arm under the piecewise-constant torque, interval by interval
f = flexlink.rhs(arm)
x = np.zeros(nx)
for k in range(N):
    seg = solve_ivp(f, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-10, atol=1e-12, args=(u_opt[:, k],))
    x = seg.y[:, -1]
result = {
    "status": sol.stats()["return_status"],
    "effort": float(dt * np.sum(u_opt**2)),
    "max_abs_torque": float(np.abs(u_opt).max()),
    "replay_final_angle_error": float(abs(x[0] - theta_f)),
    "replay_final_deflection": float(np.abs(x[arm.r:nq]).max()),
    "replay_final_rates": float(np.abs(x[nq:]).max()),
}
print(json.dumps(result, indent=2))
