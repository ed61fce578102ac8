"""Your own arm from material data: build it, look at its frequencies, move it, read the result.

    python examples/own_arm.py [OUT_DIR]

Two links of a rectangular aluminium section: EI = E b h^3 / 12 and mass_per_length = rho b h
(b across the plane of motion, h the thickness the link bends through). A bang-bang torque at the
shoulder turns the arm; the result is printed as JSON and, with OUT_DIR, written as CSV and PNG.
"""
import json
import sys
from pathlib import Path

import numpy as np

import flexlink

E, rho = 70e9, 2700.0             # aluminium: Young's modulus (Pa), density (kg/m^3)
b, h = 0.03, 0.008                # section: 30 mm wide, 8 mm thick (m)
EI = E * b * h**3 / 12            # N m^2
mass_per_length = rho * b * h     # kg/m

arm = flexlink.Arm([
    flexlink.Link(length=0.6, mass_per_length=mass_per_length, EI=EI, modes=2,
                  tip_mass=0.4, tip_inertia=2e-4, damping_ratio=0.01),      # the elbow motor at its tip
    flexlink.Link(length=0.5, mass_per_length=mass_per_length, EI=EI, modes=2,
                  tip_mass=0.2, tip_inertia=1e-4, damping_ratio=0.01),      # the payload
], hub_inertia=1e-4)

freq = flexlink.frequencies(arm)
heavier = arm.with_link(1, tip_mass=1.0)                                   # a 1 kg payload instead
freq_heavy = flexlink.frequencies(heavier)

# shoulder: +1 N m for 0.3 s, -1 N m for 0.3 s, then free; elbow: no torque
res = flexlink.simulate(arm, {"type": "bang_bang", "amplitude": [1.0, 0.0], "switch": [0.3, 0.0],
                              "stop": [0.6, 0.0]}, t_final=1.5, dt=5e-4, output_dt=5e-3)
tip_deflection = [np.abs(res.q[:, arm.r + sum(arm.modes[:i]):arm.r + sum(arm.modes[:i + 1])].sum(axis=1)).max()
                  for i in range(arm.r)]                                    # phi(L) = 1: sum of lambdas
summary = {
    "EI": EI, "mass_per_length": mass_per_length,
    "locked_hz": freq["locked_hz"], "locked_hz_1kg_payload": freq_heavy["locked_hz"],
    "free_hz": freq["free_hz"], "free_hz_1kg_payload": freq_heavy["free_hz"],
    "final_shoulder_angle": float(res.q[-1, 0]),
    "max_tip_deflection": [float(d) for d in tip_deflection],
    "max_deviation": float(res.deviation.max()),
    "status": res.status, "message": res.message,
}
print(json.dumps(summary, indent=2))
if len(sys.argv) > 1:
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    try:
        res.to_dataframe().to_csv(out / "own_arm.csv", index=False)
    except ImportError:          # pandas is optional
        np.savetxt(out / "own_arm.csv", np.column_stack([res.t, res.x, res.tau]), delimiter=",",
                   header=",".join(res.columns()[:1 + 2 * arm.nq] + res.columns()[-arm.r:]), comments="")
    import matplotlib
    matplotlib.use("Agg")
    res.plot(out / "own_arm.png", title="own arm: bang-bang at the shoulder")
