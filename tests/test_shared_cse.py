"""The shared CSE of the symbolic emission (codegen.generate.COMPOSED): ``terms`` and ``abs_terms`` are
built from the CSE of ``mass_matrix`` and ``bias`` instead of CSE'ing M and F again.  Checked on the
emitted functions themselves (evaluated by a small interpreter of their unpack / temps / outputs,
independent of any printer or compiler): the same numbers as the per-function emission, the reused
functions emitted identically, no function with more ops."""
import numpy as np
import pytest
import sympy as sp

from flexlink.codegen.chain import Topology
from flexlink.codegen.generate import COMPOSED, derive, model_functions


def _run(f, arrays):
    """Evaluate an emitted function dict on ``{array name: (samples, n) values}``, every sample at once;
    returns ``{out array: {index: values}}``."""
    env = {}

    def evaluate(e):
        e = sp.sympify(e)
        args = sorted(e.free_symbols, key=str)
        return np.broadcast_to(sp.lambdify(args, e, "numpy")(*[env[str(s)] for s in args]), (n,)).astype(float)

    n = len(next(iter(arrays.values())))
    for sym, rhs in f["unpack"]:
        if isinstance(rhs, str):  # an array reference such as "p[3]"
            name, idx = rhs[:-1].split("[")
            env[sym] = arrays[name][:, int(idx)]
        else:
            env[sym] = evaluate(rhs)
    for lhs, rhs in f["temps"]:
        env[lhs] = evaluate(rhs)
    out = {}
    for arr, i, e in f["outputs"]:
        out.setdefault(arr, {})[i] = evaluate(e)
    return out


@pytest.mark.parametrize("modes", [(1, 1), (0, 2)])
def test_composed_terms_equal_the_per_function_emission(modes):
    """Same values to rounding (1e-12 relative of the largest entry: the two CSEs group the same sums
    differently, ~1e-16 per operation over a few hundred operations), identical mass_matrix and bias,
    and no function with more ops than before (terms fewer: M and F are not CSE'd twice)."""
    topo = Topology(modes, False)
    model, rigid = derive(topo), derive(Topology((0,) * topo.r, False))
    before = {f["name"]: f for f in model_functions(topo, model, rigid, shared_cse=False)}
    after = {f["name"]: f for f in model_functions(topo, model, rigid, shared_cse=True)}
    assert list(before) == list(after)
    for name in before:
        assert after[name]["ops"] <= before[name]["ops"], name
        if name not in COMPOSED:
            assert after[name] == before[name], name  # everything else emitted exactly as before
    assert after["terms"]["ops"] < before["terms"]["ops"]
    rng = np.random.default_rng(3)
    nq, r, npar = len(model.q), topo.r, len(model.params)
    S = 5  # random states and parameter vectors, evaluated together
    a = {"q": rng.normal(size=(S, nq)) * 0.3, "qd": rng.normal(size=(S, nq)), "u": rng.normal(size=(S, r)),
         "p": rng.uniform(0.5, 2.0, size=(S, npar)), "z": rng.normal(size=(S, nq)) * 0.3,
         "zd": rng.normal(size=(S, nq))}
    for name in COMPOSED:
        b, c = _run(before[name], a), _run(after[name], a)
        assert b.keys() == c.keys() and all(b[k].keys() == c[k].keys() for k in b)
        for arr in b:
            x, y = np.array(list(b[arr].values())), np.array([c[arr][i] for i in b[arr]])
            assert np.abs(x).max() > 0 and np.abs(x - y).max() <= 1e-12 * np.abs(x).max(), (name, arr)
