"""The set-up of a fit: the records as ``Experiment``s, the initial-state unknowns, the RK4 step the
first guess needs, the engine.

The records arrive as columns (``t``, the applied torques ``tau_1..tau_r``, measured columns named as
``sensitivity.output_columns`` names them); reading them from files, and the scenario paths that name
the fitted quantities, are the application's.  Errors are ``InputError``s whose message names the
record or the option (``--fit-initial``, ``--engine``), one line each.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..model.arm import Arm
from ..model.limits import InputError
from .problem import Experiment, Parameter
from .sensitivity import output_columns

__all__ = ["ENGINES", "FIT_INITIAL", "choose_engine", "experiment", "initial_state", "initial_unknowns", "rk4_step"]

FIT_INITIAL = ("q", "qd", "all")
ENGINES = ("auto", "c", "casadi")


def initial_state(arm: Arm, initial_q: np.ndarray | None, initial_qd: np.ndarray | None) -> np.ndarray:
    """The state ``(q, qd)`` every record starts from: the scenario's, zero where it gives none."""
    return np.concatenate(
        [
            np.zeros(arm.nq) if initial_q is None else initial_q,
            np.zeros(arm.nq) if initial_qd is None else initial_qd,
        ]
    )


def experiment(data: dict, arm: Arm, x0: np.ndarray, name: str) -> Experiment:
    """A record given as ``{column: values}`` -> an ``Experiment`` starting at ``x0``; every column a
    known one with the same number of finite values, ``t`` and the torques present, one measured."""
    if not isinstance(data, dict):
        raise InputError(f"{name}: data must be a CSV file or a dict of columns")
    cols = {str(k): np.asarray(v, float).ravel() for k, v in data.items()}
    for c in ["t"] + [f"tau_{i + 1}" for i in range(arm.r)]:
        if c not in cols:
            raise InputError(f"{name}: missing column {c!r}")
    measured = {c: v for c, v in cols.items() if c in output_columns(arm)}
    unknown = sorted(set(cols) - set(measured) - {"t", *(f"tau_{i + 1}" for i in range(arm.r))})
    if unknown:
        raise InputError(f"{name}: unknown column {unknown[0]!r} (allowed: {', '.join(output_columns(arm))})")
    if not measured:
        raise InputError(f"{name}: no measured column")
    n = cols["t"].size
    for c, v in cols.items():
        if v.size != n or not np.all(np.isfinite(v)):
            raise InputError(f"{name}: column {c} must have {n} finite values")
    tau = np.stack([cols[f"tau_{i + 1}"] for i in range(arm.r)], axis=1)
    return Experiment(cols["t"], tau, measured, np.asarray(x0, float), name)


def initial_unknowns(what: str | None, exps: Sequence[Experiment], nq: int) -> list[Parameter]:
    """The initial-state components ``what`` (``q``, ``qd``, ``all``) of every record as unknowns,
    first guessed at the scenario's initial state."""
    if what is None:
        return []
    if what not in FIT_INITIAL:
        raise InputError(f"--fit-initial: must be one of {', '.join(FIT_INITIAL)}, got {what!r}")
    idx = {"q": range(nq), "qd": range(nq, 2 * nq), "all": range(2 * nq)}[what]
    out = []
    for ei, e in enumerate(exps):
        prefix = f"{e.name}:" if len(exps) > 1 else ""
        for i in idx:
            name = f"initial_q.{i + 1}" if i < nq else f"initial_qd.{i - nq + 1}"
            out.append(Parameter(prefix + name, float(e.x0[i]), False, state=(ei, i)))
    return out


def rk4_step(arm0: Arm, initial_q: np.ndarray | None, dt: float, say: Callable[[str], None]) -> float:
    """The longest RK4 step of the fit: the scenario's ``dt``, shortened (and said) when the first
    guess's fastest linear mode at ``initial_q`` needs shorter steps to stay inside RK4's region."""
    from ..model.stability import RK4_MARGIN, fastest_linear_rate

    rate = fastest_linear_rate(arm0, initial_q)
    max_step = dt
    if rate * max_step > RK4_MARGIN:  # the first guess's fastest mode against the scenario's step
        max_step = 0.8 * RK4_MARGIN / rate
        say(
            f"the first guess's fastest mode ({rate:.4g} rad/s) needs RK4 steps below {RK4_MARGIN / rate:.3g} s: "
            f"using {max_step:.3g} s"
        )
    return max_step


def choose_engine(engine: str, say: Callable[[str], None]) -> str:
    """``"c"`` or ``"casadi"`` for ``engine`` (``"auto"``: C when a compiler is present, else said)."""
    if engine not in ENGINES:
        raise InputError(f"--engine: must be auto, c or casadi, got {engine!r}")
    if engine != "auto":
        if engine == "c":
            from ..backends.build import require_compiler

            require_compiler()
        return engine
    try:
        from ..backends.build import require_compiler

        require_compiler()
        return "c"
    except Exception:  # noqa: BLE001 -- no compiler: CasADi's virtual machine, same arithmetic
        say("no C compiler: the sensitivities run on CasADi's virtual machine (slower, same numbers)")
        return "casadi"
