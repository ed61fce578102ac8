"""State-feedback LQR for a two-link flexible arm: linearize, design with python-control, simulate
the nonlinear arm with scipy's solve_ivp.

    python examples/lqr_solve_ivp.py          (needs the 'control' extra: pip install control)

The arm moves from rest at theta = (0, 0) to theta* = (0.6, -0.4) rad under u = -K (x - x*), K the
LQR gain of the model linearized at the target (no gravity, so x* = [theta*, 0; 0] is an
equilibrium with zero torque). Prints the closed-loop poles, and the final errors as JSON.
"""
import json

import control
import numpy as np
from scipy.integrate import solve_ivp

import flexlink

# two steel links, 1 cm x 1 cm section (EI = E b h^3 / 12, rho b h), 2 modes each, a 0.5 kg payload
E, rho, b, h = 200e9, 7850.0, 0.01, 0.01
steel = dict(mass_per_length=rho * b * h, EI=E * b * h**3 / 12, modes=2)
arm = flexlink.Arm([flexlink.Link(length=0.5, tip_mass=0.3, tip_inertia=2e-4, damping_ratio=0.01, **steel),
                    flexlink.Link(length=0.5, tip_mass=0.5, tip_inertia=1e-3, damping_ratio=0.01, **steel)],
                   hub_inertia=1e-3)
nq = arm.nq

target = np.zeros(2 * nq)
target[:2] = [0.6, -0.4]
lin = flexlink.linearize(arm, target[:nq])             # A, B, C, D with named states and inputs
sys = lin.to_control()                                  # control.StateSpace
assert np.abs(lin.xdot0).max() < 1e-9, "the target is an equilibrium"

# weights: joint angles (rad), modal coordinates (m: 1 mm of deflection counts like 0.03 rad), rates
Q = np.diag([100.0] * arm.r + [1e3] * (nq - arm.r) + [1.0] * arm.r + [0.1] * (nq - arm.r))
R = np.eye(arm.r)
K, _, poles = control.lqr(sys, Q, R)
K = np.asarray(K)


def policy(t, x):
    return -K @ (x - target)


f = flexlink.rhs(arm)                                  # f(t, x, u): the compiled model when a compiler is there
sol = solve_ivp(f, (0.0, 3.0), np.zeros(2 * nq), method="DOP853", rtol=1e-8, atol=1e-10, args=(policy,),
                dense_output=True)
xf = sol.y[:, -1]
torque = np.array([policy(t, x) for t, x in zip(sol.t, sol.y.T)])
result = {
    "backend": f.backend,
    "success": bool(sol.success),
    "slowest_pole_real": float(np.max(np.real(poles))),
    "final_angle_error": np.abs(xf[:2] - target[:2]).tolist(),
    "final_max_deflection": float(np.abs(xf[arm.r:nq]).max()),
    "max_abs_torque": np.abs(torque).max(axis=0).tolist(),
    "rhs_evaluations": int(sol.nfev),
}
print("closed-loop poles (linear model), slowest first:")
for p in sorted(poles, key=lambda z: -z.real)[:6]:
    print(f"  {p.real:+10.4f} {p.imag:+10.4f}i")
print(json.dumps(result, indent=2))
