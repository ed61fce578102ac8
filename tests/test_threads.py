"""The batched forward dynamics and RK4 on several threads (runtime/backends/c/flexlink_runtime.c):
every row is the same arithmetic whatever the split, so the results are compared bit for bit with the
one-thread call (no tolerance), including the failing rows' report."""

import numpy as np
import pytest
from conftest import random_arm


def _states(rng, arm, n, scale=1e-2):
    q = rng.normal(size=(n, arm.nq))
    q[:, arm.r:] *= scale
    return q, rng.normal(size=(n, arm.nq)), rng.normal(size=(n, arm.r))


@pytest.mark.parametrize("modes, assembly", [((2, 2), "symbolic"), ((2, 1, 3), "recursive")])
def test_threads_give_the_one_thread_bits(modes, assembly, rng):
    from flexlink.runtime.backends.compiled import CompiledModel

    arm = random_arm(rng, modes, gravity=9.81, damping=True)
    one = CompiledModel(arm, assembly=assembly, threads=1)
    q, qd, u = _states(rng, arm, 3001)  # not a multiple of the thread counts
    want = one.forward_dynamics(q, qd, u)
    x = np.concatenate([q, qd], axis=1)
    xw, sw, ew = one.rk4_hold(x[:600], u[:600], 1e-4, 5, end_effector=True)
    assert not np.array_equal(xw, x[:600]) and np.all(sw == 0)
    for threads in (2, 3, 8):
        cm = CompiledModel(arm, assembly=assembly, threads=threads)
        assert np.array_equal(cm.forward_dynamics(q, qd, u), want)
        xg, sg, eg = cm.rk4_hold(x[:600], u[:600], 1e-4, 5, end_effector=True)
        assert np.array_equal(xg, xw) and np.array_equal(sg, sw) and np.array_equal(eg, ew)
    # the C call itself with more threads than rows and than the runtime's cap
    lib = one.lib
    out = np.empty_like(want[:5])
    qs, qds, us = (np.ascontiguousarray(a[:5]) for a in (q, qd, u))
    assert lib.fn("forward_dynamics_batch_threads")(5, lib.ptr(qs), lib.ptr(qds), lib.ptr(us), lib.ptr(one.p), 0,
                                                    lib.ptr(out), 1000) == 0
    assert np.array_equal(out, want[:5])


def test_threads_report_the_first_failing_row(rng):
    """Stiffened links at large modal amplitudes: some rows' mass matrices are indefinite; every split
    reports the same first failing row (1 + its index) and the same per-row RK4 status."""
    from dataclasses import replace

    from flexlink.runtime.backends.compiled import CompiledModel, SimulationError
    from flexlink.runtime.model.arm import Arm

    base = random_arm(rng, (1, 2), gravity=9.81, damping=True)
    arm = Arm([replace(lk, geometric_stiffening=True) for lk in base.links], gravity=base.gravity,
              hub_inertia=base.hub_inertia)
    q, qd, u = _states(rng, arm, 2000, scale=1e-3)
    one = CompiledModel(arm, assembly="recursive", threads=1)
    lib = one.lib

    def first_bad(threads):
        out = np.empty_like(q)
        return lib.fn("forward_dynamics_batch_threads")(len(q), lib.ptr(q), lib.ptr(qd), lib.ptr(u), lib.ptr(one.p),
                                                        0, lib.ptr(out), threads)

    bad = first_bad(1)
    assert 0 < bad < len(q) // 4  # a failure early in the first chunk of any split
    assert all(first_bad(t) == bad for t in (2, 3, 8))
    with pytest.raises(SimulationError, match=f"row {bad - 1} "):
        CompiledModel(arm, assembly="recursive", threads=2).forward_dynamics(q, qd, u)
    x = np.concatenate([q, qd], axis=1)
    _, s1, _ = one.rk4_hold(x, u, 1e-5, 2)
    assert 0 < np.count_nonzero(s1) < len(q)
    _, s2, _ = CompiledModel(arm, assembly="recursive", threads=2).rk4_hold(x, u, 1e-5, 2)
    assert np.array_equal(s1, s2)


def test_thread_count_default_and_setting(monkeypatch):
    from flexlink.runtime.backends.threads import default_threads

    monkeypatch.setenv("FLEXLINK_THREADS", "3")
    assert default_threads() == 3
    for bad in ("0", "-1", "two"):
        monkeypatch.setenv("FLEXLINK_THREADS", bad)
        with pytest.raises(ValueError, match="FLEXLINK_THREADS"):
            default_threads()
    monkeypatch.delenv("FLEXLINK_THREADS")
    assert default_threads() >= 1


@pytest.mark.parametrize("var, value", [("FLEXLINK_THREADS", "two"), ("FLEXLINK_THREADS", "0"),
                                        ("FLEXLINK_ASSEMBLY", "fast")])
def test_a_bad_environment_setting_is_one_line_exit_2(var, value, tmp_path, monkeypatch, capsys):
    """A run on the compiled backend refuses a bad $FLEXLINK_THREADS / $FLEXLINK_ASSEMBLY as bad input:
    one line naming the variable, exit 2, nothing written."""
    from conftest import ROOT

    from flexlink.runtime.app.cli import main

    monkeypatch.setenv(var, value)
    out = tmp_path / "out"
    assert main(["simulate", str(ROOT / "scenarios" / "ch2_ex3.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]] and err[0].startswith(f"flexlink: {var}: ") and repr(value) in err[0]
    assert not out.exists()
