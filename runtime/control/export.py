"""The IMC/RLC controller as ONE discrete-time step, in standalone C.

The continuous loop (``imc.build_closed_loop``) evaluates the law at every RK4 stage.  A real-time
computer reads the measurements ``y_k = [theta, theta', Lambda](t_k)`` at ``t_k = k Ts`` and holds its
torque until ``t_{k+1}``.  ``step_function`` is that controller:

- ``u_k = tau_s(y_k, r_d(t_k)) - K_c(s_k) zh_k`` (saturated when ``[input] saturation`` is set), the
  continuous law's torque at the sample, with ``s_k`` the measured scheduled joint angle;
- ``zh_{k+1}``: the observer ``zh' = sqrt(mu) (A_z zh - B_z K_c zh + K_o (y - C_z zh))`` integrated
  over one sample by ``m`` classical RK4 sub-steps of ``Ts / m`` with the measurements, the gains and
  ``r_d`` held at their ``t_k`` values (a zero-order hold of everything the observer reads, which is
  what the sampled computer knows), ``m`` the smallest count with ``|s|_max Ts / m <= 0.5`` for the
  fastest closed-loop or observer pole (RK4's error per step ~ (|s| h)^5 / 120 < 3e-4 there).

``export_sources`` renders the C (templates under ``templates/c/controller/``): the CasADi-generated
law (parameters, ``mu``, ``K_P``, ``K_D`` and the path folded in as constants), the gain tables and the
step wrapper (schedule lookup, input and output checks).  ``CompiledStep`` compiles THE SAME sources
through cffi for the sampled-data simulation (``runtime/control/sampled.py``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.parameters import parameter_vector
from .imc import ControllerSpec, Design, _poly_path_sx

if TYPE_CHECKING:  # imported where they are used: exporting needs them, importing this module does not
    import casadi
    import jinja2

__all__ = [
    "EXPORT_CFLAGS",
    "STATUS_CODES",
    "SUBSTEP_BOUND",
    "CompiledStep",
    "ExportPlan",
    "export_sources",
    "fastest_pole",
    "plan",
    "sil_context",
    "step_function",
    "substeps",
]

SUBSTEP_BOUND = 0.5  # |s|_max h for the observer's RK4 sub-steps
# the flags the exported controller is compiled with in the simulator and by its host Makefile:
# -ffp-contract=off keeps a * b + c two roundings on every target, so the two agree bit for bit
EXPORT_CFLAGS = ("-O2", "-std=c99", "-fno-math-errno", "-ffp-contract=off", "-g0")
STATUS_CODES = {
    0: "ok",
    1: "schedule range left (u uses the gains held at the table's nearest end)",
    2: "non-finite measurement (u = 0, state not advanced)",
    3: "non-finite torque or observer state (u = 0, state not advanced)",
}


def fastest_pole(des: Design) -> float:
    """``|s|`` (rad/s, real time) of the fastest controller or observer pole over the schedule."""
    return float(
        max(max(np.abs(c).max() for c in des.controller_poles), max(np.abs(o).max() for o in des.observer_poles))
        * np.sqrt(des.mu)
    )


def substeps(des: Design, Ts: float) -> int:
    """RK4 sub-steps of the observer per sample: ``ceil(|s|_max Ts / SUBSTEP_BOUND)``, at least 1."""
    return max(1, math.ceil(fastest_pole(des) * Ts / SUBSTEP_BOUND))


def step_function(arm, spec: ControllerSpec, des: Design, model_name: str, Ts: float) -> casadi.Function:
    """``casadi.Function`` ``flx_law(y, zh, t, g) -> (u, zh_next)``: one sample of the controller.

    ``y`` (2 r + nL) the measurements at ``t``, ``zh`` (2 nL) the observer state, ``g`` the scheduled
    gains ``[vec(K_c); vec(K_o)]`` (column-major) looked up at ``y[schedule_joint]``."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions
    from .manifold import controller_terms

    fns = casadi_functions(model_name)
    r, nq = arm.r, arm.nq
    nL = nq - r
    linear = arm.model == "linear"
    terms = controller_terms(fns, r, nq, linear=linear, invariant_first_angle=not arm.gravity)
    y, zh, t = ca.SX.sym("y", 2 * r + nL), ca.SX.sym("zh", 2 * nL), ca.SX.sym("t")
    g = ca.SX.sym("g", r * 2 * nL + 2 * nL * nL)
    th, dth, lam = y[:r], y[r : 2 * r], y[2 * r :]
    rd = _poly_path_sx(ca, t, spec.path)
    p = ca.DM(parameter_vector(arm))
    mu = float(des.mu)
    T = terms(theta=th, dtheta=dth, Lambda=lam, rd=rd, p=p, KP=spec.KP, KD=spec.KD, mu=mu)
    eps2 = 1.0 / mu
    if spec.kind == "imc":
        tau_s, h1 = T["tau0"] + eps2 * T["tau2"], T["h10"] + eps2 * T["h12"]
    else:
        tau_s, h1 = T["tau0"], T["h10"]
    yf = lam / eps2 - h1
    Kc = ca.reshape(g[: r * 2 * nL], r, 2 * nL)
    Ko = ca.reshape(g[r * 2 * nL :], 2 * nL, nL)
    tau = tau_s - Kc @ zh
    if spec.saturation is not None:
        sat = ca.DM(spec.saturation)
        tau = ca.fmin(ca.fmax(tau, -sat), sat)
    Az, Bz = T["Az"], T["Bz"]
    Bz_used = ca.horzcat(*[Bz[:, j] if j in spec.actuators else ca.SX.zeros(2 * nL, 1) for j in range(r)])
    Cz = ca.horzcat(ca.SX.eye(nL), ca.SX.zeros(nL, nL))
    sqrt_mu = math.sqrt(mu)

    def f(z):  # the continuous observer with y, the gains and r_d held
        return (Az @ z - Bz_used @ (Kc @ z) + Ko @ (yf - Cz @ z)) * sqrt_mu

    m = substeps(des, Ts)
    h = Ts / m
    z = zh
    for _ in range(m):
        k1 = f(z)
        k2 = f(z + h / 2 * k1)
        k3 = f(z + h / 2 * k2)
        k4 = f(z + h * k3)
        z = z + h / 6 * (((k1 + 2 * k2) + 2 * k3) + k4)
    return ca.Function("flx_law", [y, zh, t, g], [ca.cse(tau), ca.cse(z)], ["y", "zh", "t", "g"], ["u", "zh_next"])


_DEF = re.compile(
    r"^(?:CASADI_SYMBOL_EXPORT |static )?(?:int|void|casadi_real|casadi_int|const casadi_int\*) "
    r"(\w+)\(([^)]*)\) \{$"
)


def _clean_casadi(src: str) -> str:
    """CasADi's generated C with a ``(void)`` use of every parameter of each function it defines (its
    calling convention passes work arrays and a memory index that simple functions never read), so it
    compiles under ``-Wall -Wextra -pedantic -Werror`` without suppressing any warning."""
    out = []
    for line in src.splitlines():
        out.append(line)
        mt = _DEF.match(line)
        if mt and mt.group(2).strip() not in ("", "void"):
            names = [a.strip().split()[-1].lstrip("*") for a in mt.group(2).split(",")]
            out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"


def _c(x: float) -> str:
    """A double as an exact C99 hexadecimal literal."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite constant {x!r} in the exported controller")
    return x.hex() if x != 0 else "0.0"


@dataclass
class ExportPlan:
    """What the templates need: sizes, the schedule tables, the law's C and its work sizes."""

    ny: int
    nu: int
    nz: int
    ng: int
    Ts: float
    substeps: int
    sched: int
    grid: np.ndarray
    table: np.ndarray  # (points, ng): [vec(Kc_k); vec(Ko_k)]
    law_c: str
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int
    kind: str
    scenario: str
    path_duration: float


def plan(arm, spec: ControllerSpec, des: Design, model_name: str, Ts: float, scenario: str = "") -> ExportPlan:
    import casadi as ca

    law = step_function(arm, spec, des, model_name, Ts)
    cg = ca.CodeGenerator(
        "flx_ctrl_law.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}
    )
    cg.add(law)
    r, nL = arm.r, arm.nq - arm.r
    table = np.hstack([np.array([K.ravel(order="F") for K in des.Kc]), np.array([K.ravel(order="F") for K in des.Ko])])
    return ExportPlan(
        2 * r + nL,
        r,
        2 * nL,
        table.shape[1],
        float(Ts),
        substeps(des, Ts),
        spec.schedule_joint,
        np.asarray(des.grid, float),
        table,
        _clean_casadi(cg.dump()),
        law.sz_arg(),
        law.sz_res(),
        law.sz_iw(),
        law.sz_w(),
        spec.kind,
        scenario,
        float(spec.path.duration),
    )


def _env() -> jinja2.Environment:
    import jinja2

    from flexlink.codegen.data import data_path

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(data_path("templates") / "c" / "controller")),
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )
    env.filters["c"] = _c
    return env


def sil_context(arm, spec: ControllerSpec, sim, Ts: float) -> dict:
    """What ``host/sil.c`` needs: the simulated arm's generated model C with the flexlink C runtime
    (``host/plant/``), its parameter vector, the initial state, the plant step (the scenario's ``dt``,
    or the largest ``Ts / n`` below it) and the number of samples to ``t_final``."""
    from ..backends.compiled import choose_assembly, model_directory, runtime_sources
    from .imc import plant_arm

    topo = arm.topology()
    d = model_directory(topo, None, choose_assembly(topo))
    cname = topo.name.replace("-", "_")
    header = (d / f"{cname}.h").read_text()
    # the generated header's comments point at the derivation's private notes: not for the exported copy
    header = re.sub(r"\(MODEL\.md section \d+, ", "(", re.sub(r" \(MODEL\.md section \d+\)", "", header))
    sources, _, _ = runtime_sources(
        cname, header, (d / f"{cname}.c").read_text(), (d / f"{cname}.cdef").read_text(), units=1
    )
    steps = max(1, math.ceil(Ts / sim.dt - 1e-9))
    x0 = np.zeros(2 * arm.nq)
    if sim.initial_q is not None:
        x0[: arm.nq] = sim.initial_q
    if sim.initial_qd is not None:
        x0[arm.nq :] = sim.initial_qd
    return {
        "cname": cname,
        "nq": arm.nq,
        "dt": Ts / steps,
        "steps": steps,
        "samples": round(sim.t_final / Ts) + 1,
        "plant_p": parameter_vector(plant_arm(arm, spec)),
        "x0": x0,
        "factors": bool(spec.plant_factors),
        "files": {f"host/plant/{k}": v for k, v in sources.items()},
    }


def export_sources(pl: ExportPlan, sil: dict | None = None) -> dict[str, str]:
    """``{relative path: text}`` of the exported directory (``include/``, ``src/``, ``host/``);
    ``sil`` (``sil_context``): also the software-in-the-loop program and its plant."""
    env = _env()
    ctx = {"p": pl, "codes": STATUS_CODES, "cflags": " ".join(EXPORT_CFLAGS[:-1]), "sil": sil}
    files = {
        "include/flexlink_controller.h": env.get_template("flexlink_controller.h.j2").render(**ctx),
        "src/flexlink_controller.c": env.get_template("flexlink_controller.c.j2").render(**ctx),
        "src/flx_ctrl_law.c": pl.law_c,
    }
    for name in ("Makefile", "replay.c", "bench.c"):
        files[f"host/{name}"] = env.get_template(f"host/{name}.j2").render(**ctx)
    if sil is not None:
        files["host/sil.c"] = env.get_template("host/sil.c.j2").render(**ctx)
        files.update(sil["files"])
    return files


CDEF = """
typedef struct { double zh[%(nz)d]; double t; long k; int status; } flx_ctrl_state;
void flx_ctrl_init(flx_ctrl_state *s);
int flx_ctrl_step(flx_ctrl_state *s, const double *y, double *u);
"""


class CompiledStep:
    """The exported sources (``src/*.c`` and the header) compiled into the process through cffi with
    ``EXPORT_CFLAGS``: ``init()``, then ``step(y) -> (status, u)`` once per sample."""

    def __init__(self, pl: ExportPlan):
        from ..backends.build import build_extension

        files = export_sources(pl)
        self.sources = {k: v for k, v in files.items() if k.startswith(("src/", "include/"))}
        sources = {k.split("/")[-1]: v for k, v in self.sources.items()}
        cdef = CDEF % {"nz": pl.nz}
        self.module = build_extension("flx_ctrl", sources, cdef, "flexlink_controller.h", flags=EXPORT_CFLAGS)
        self.ffi, self.lib = self.module.ffi, self.module.lib
        self.plan = pl
        self.state = self.ffi.new("flx_ctrl_state *")
        self.y = np.zeros(pl.ny)
        self.u = np.zeros(pl.nu)
        self._py = self.ffi.cast("double *", self.ffi.from_buffer(self.y))
        self._pu = self.ffi.cast("double *", self.ffi.from_buffer(self.u))

    def init(self) -> None:
        self.lib.flx_ctrl_init(self.state)

    def step(self, y) -> tuple:
        self.y[...] = y
        status = self.lib.flx_ctrl_step(self.state, self._py, self._pu)
        return int(status), self.u.copy()

    def zh(self) -> np.ndarray:
        return np.array([self.state.zh[i] for i in range(self.plan.nz)])
