"""Opt-in pytest plugin for the tolerance audit (tests/TOLERANCES.md): records what every passing
comparison observed against its bound, so runs under other numerics can be compared.

    TOLREC=/tmp/run.rec python -m pytest -p tolerance_record -o enable_assertion_pass_hook=true ...

(``tests`` on the import path, as the suite's own conftest has it.)  Each line: test id, line, the
assertion, and pytest's explanation of it (``observed < bound`` with the values), or, for
``np.allclose`` / ``np.isclose`` / ``np.testing.assert_allclose`` calls made from a test file, the
largest ``|a - b|`` and the largest ``|a - b| / (atol + rtol |b|)``.  Not loaded unless asked for.
"""
import os
import sys

import numpy as np

_current = ["?"]


def _out(node: str, lineno: int, orig: str, expl: str) -> None:
    path = os.environ.get("TOLREC")
    if path:
        with open(path, "a") as fh:
            fh.write(f"{node}\t{lineno}\t{' '.join(orig.split())[:160]}\t{' '.join(expl.split())[:400]}\n")


def pytest_runtest_setup(item) -> None:
    _current[0] = item.nodeid


def pytest_assertion_pass(item, lineno, orig, expl) -> None:
    _out(item.nodeid, lineno, orig, expl)


def _ratio(a, b, rtol, atol):
    a = np.asarray(a)
    b = np.asarray(b)
    kind = complex if np.iscomplexobj(a) or np.iscomplexobj(b) else float
    a, b = a.astype(kind), b.astype(kind)
    d = np.abs(a - b)
    den = atol + rtol * np.abs(b)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > 0, d / den, np.where(d > 0, np.inf, 0.0))
    return (float(r.max()), float(d.max())) if r.size else (0.0, 0.0)


def _wrap(name, fn, defaults):
    def wrapper(a, b, *args, **kw):
        rtol = kw.get("rtol", args[0] if args else defaults[0])
        atol = kw.get("atol", args[1] if len(args) > 1 else defaults[1])
        res = fn(a, b, *args, **kw)
        frame = sys._getframe(1)
        if f"{os.sep}tests{os.sep}" in frame.f_code.co_filename:
            try:
                ratio, diff = _ratio(a, b, rtol, atol)
            except (TypeError, ValueError):
                return res
            _out(_current[0], frame.f_lineno, f"{name}(rtol={rtol}, atol={atol})",
                 f"{diff:.3e} < ({ratio:.3e} of the bound)")
        return res
    return wrapper


def pytest_configure(config) -> None:
    np.allclose = _wrap("allclose", np.allclose, (1e-5, 1e-8))
    np.isclose = _wrap("isclose", np.isclose, (1e-5, 1e-8))
    np.testing.assert_allclose = _wrap("assert_allclose", np.testing.assert_allclose, (1e-7, 0.0))
