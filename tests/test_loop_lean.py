"""The closed loop's leaner graph, piece by piece: divisions by parameters as
products with reciprocals, the desired path once per duration, the fused directional derivatives
of the controller terms. Each against the form it replaces, on random inputs."""
import warnings

import numpy as np

from conftest import ROOT


def _count(ca, f, op):
    return sum(f.instruction_id(k) == op for k in range(f.n_instructions()))


def test_parametric_reciprocals_rewrites_only_divisions_by_fixed_values():
    import casadi as ca
    from flexlink.runtime.control.graphpass import parametric_reciprocals
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    k = p[0] * p[1] + 1
    ex = ca.vertcat(x[0] / p[0] + x[1] / p[0],      # one divisor, used twice: one reciprocal
                    ca.sin(x[2]) / k,               # a parameter-only expression
                    x[0] / (x[1] + 2),              # varying divisor: stays a division
                    p[1] / p[0],                    # parameter / parameter: left alone (hoisting takes it)
                    x[2] / 4.0)                     # a constant divisor
    f = ca.Function("f", [x, p], [ex])
    g, d = parametric_reciprocals(ca, f, [1])
    assert d.numel() == 3 and g.n_in() == 3
    dfun = ca.Function("d", [x, p], [d])
    rng = np.random.default_rng(4)
    for _ in range(5):
        xv, pv = rng.normal(size=3), rng.uniform(0.5, 2.0, size=2)
        r = 1 / np.array(dfun(xv, pv)).ravel()
        a, b = np.array(f(xv, pv)).ravel(), np.array(g(xv, pv, r)).ravel()
        # x * fl(1/d) against fl(x/d): at most ~1.5 units in the last place per quotient; the terms are
        # O(1) (x standard normal, divisors in [0.5, 3]), the first entry a sum of two: 2e-15 absolute
        assert np.all(np.abs(a - b) <= 2e-15 * (1 + np.abs(a)))
    assert _count(ca, f, ca.OP_DIV) == 6
    assert _count(ca, g, ca.OP_DIV) == 2        # the varying divisor's and the parameter-only one


def test_parametric_reciprocals_rebuilds_every_elementary_operation():
    """A graph without divisions comes back operation for operation: bitwise the same values."""
    import casadi as ca
    from flexlink.runtime.control.graphpass import parametric_reciprocals
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    ex = ca.vertcat(ca.fmin(x[0], p) + ca.fmax(x[1], 0.5), ca.if_else(x[0] > p, ca.sqrt(ca.fabs(x[1])), x[0] ** 3),
                    ca.atan2(x[0], x[1]) * ca.exp(-x[0] ** 2) - ca.log(1 + x[1] ** 2), -ca.tanh(p * x[0]),
                    ca.fabs(x[0]) ** p)
    f = ca.Function("f", [x, p], [ex])
    g, d = parametric_reciprocals(ca, f, [1])
    assert d.numel() == 0 and g.n_instructions() == f.n_instructions()
    rng = np.random.default_rng(7)
    for _ in range(5):
        xv, pv = rng.normal(size=2), rng.uniform(0.5, 2.0)
        assert np.array_equal(np.array(f(xv, pv)), np.array(g(xv, pv, np.zeros(0))))


def test_hoist_with_reciprocals_is_the_same_function():
    import casadi as ca
    from flexlink.runtime.control.loopgraph import hoist
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 3)
    out = ca.vertcat((x[0] * p[0] + x[1]) / (p[1] * p[2]), x[1] / p[2] - ca.cos(x[0]) / p[2])
    f = ca.Function("f", [x, p], [out])
    main, pre = hoist(ca, "h", [x, p], [out], p)
    assert _count(ca, main, ca.OP_DIV) == 0
    rng = np.random.default_rng(5)
    for _ in range(5):
        xv, pv = rng.normal(size=2), rng.uniform(0.5, 2.0, size=3)
        a, b = np.array(f(xv, pv)).ravel(), np.array(main(xv, pv, pre(pv))).ravel()
        assert np.allclose(a, b, rtol=1e-14, atol=0)   # reordered and reciprocal rounding only


def test_lean_path_is_the_path_as_first_written():
    """r_d and its four derivatives: the lean graph (u and the polynomial once per duration, scale
    as a product) against the graph as first written and the numpy path, before, at and after T."""
    import casadi as ca
    from loop_reference import first_path_sx

    from flexlink.runtime.control.imc import _poly_path_sx
    from flexlink.runtime.model.trajectories import PolynomialPath
    path = PolynomialPath([1.0471975511965976, 0.7853981633974483], 3.0, initial=[0.1, -0.2])
    t = ca.SX.sym("t")
    lean = ca.Function("lean", [t], [_poly_path_sx(ca, t, path)])
    first = ca.Function("first", [t], [first_path_sx(ca, t, path)])
    assert lean.n_instructions() < 0.7 * first.n_instructions()
    assert _count(ca, lean, ca.OP_DIV) == 1 < _count(ca, first, ca.OP_DIV)   # t / T, once
    for tv in (0.0, 0.37, 1.5, 2.999, 3.0, 4.2):
        a, b = np.array(lean(tv)), np.array(first(tv))
        scale = np.abs(b).max(axis=0) + 1e-300
        assert np.all(np.abs(a - b).max(axis=0) <= 1e-14 * np.maximum(scale, 1.0))
        for k in range(5):
            assert np.allclose(a[:, k], path(tv, k), rtol=1e-12, atol=1e-12)


def test_fused_controller_terms_are_the_summed_ones():
    """Every output of the controller terms with one directional derivative per total derivative /
    eps expansion against the sum of one per argument (ch6's arm, random states): the same
    derivatives, summed in another order, so 1e-12 of each output's size."""
    import casadi as ca  # noqa: F401
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.control.manifold import controller_terms
    from flexlink.runtime.model.parameters import parameter_vector
    sc = load_scenario(ROOT / "scenarios" / "ch6_tf3.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    arm = sc.arm
    fns = casadi_functions("r2_n1-1")
    fused = controller_terms(fns, arm.r, arm.nq, invariant_first_angle=True, fused=True)
    summed = controller_terms(fns, arm.r, arm.nq, invariant_first_angle=True, fused=False)
    assert fused.n_instructions() < summed.n_instructions()
    p = parameter_vector(arm)
    rng = np.random.default_rng(6)
    for _ in range(4):
        args = (rng.normal(size=2), rng.normal(size=2), rng.normal(size=2) * 1e-3, rng.normal(size=(2, 5)), p,
                spec.KP, spec.KD, 3.7)
        for name, a, b in zip(fused.name_out(), fused(*args), summed(*args)):
            a, b = np.array(a), np.array(b)
            assert np.abs(a - b).max() <= 1e-12 * max(np.abs(b).max(), 1e-300), name
