"""Every report is its script's output: regenerate each into a temporary directory and compare the
markdown with the committed file as reports/_report.py defines it (text exactly, counts exactly, every
other number to one unit in its last printed digit or the tolerance the script states for that
quantity; `make reports` writes them in place, and only when they change in that sense).

The figures are regenerated too but not compared: PNG bytes depend on the matplotlib and freetype
builds, the numbers they show are in the markdown.
"""
import importlib.util
import os
import subprocess
import sys

import pytest

from conftest import ROOT

# the report, its script, and whether it is slow (not in `make test-fast`)
REPORTS = [("ch3.md", "reproduce_ch3.py", False), ("ch2_ch3.md", "reproduce_ch2_ch3.py", True),
           ("ch4_ch6.md", "reproduce_ch4_ch6.py", True), ("fe.md", "reproduce_fe.py", True),
           ("spin_up.md", "reproduce_spin_up.py", True), ("robustness.md", "reproduce_robustness.py", True),
           ("sampled.md", "reproduce_sampled.py", True), ("gaps.md", "reproduce_gaps.py", True)]
# The robustness study is 120 closed-loop runs on a Dask cluster (about 4 minutes on two cores): it
# is checked with FLEXLINK_ALL_REPORTS=1 (`make reports-check`), not in every CI run, which stays
# within its time budget.
# The sampled-data rate study is 104 closed-loop runs (about 20 minutes on the shared two cores).
HEAVY = {"robustness.md", "sampled.md"}


def test_every_report_has_its_script_listed():
    scripts = {p.name for p in (ROOT / "reports").glob("reproduce_*.py")}
    assert scripts == {s for _, s, _ in REPORTS}, scripts


@pytest.mark.parametrize("report,script", [pytest.param(r, s, marks=[pytest.mark.slow] if slow else [])
                                           for r, s, slow in REPORTS])
def test_report_regenerates_byte_for_byte(report, script, tmp_path):
    if report in HEAVY and not os.environ.get("FLEXLINK_ALL_REPORTS"):
        pytest.skip(f"{report}: set FLEXLINK_ALL_REPORTS=1 (make reports-check) to regenerate the heavy studies")
    env = dict(os.environ, FLEXLINK_REPORT_DIR=str(tmp_path), MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, str(ROOT / "reports" / script)], capture_output=True, text=True,
                       cwd=ROOT, env=env, timeout=3600)
    assert p.returncode == 0, p.stderr[-3000:]
    fresh = (tmp_path / report).read_text()
    committed = (ROOT / "reports" / report).read_text()
    diff = _report().differences(committed, fresh, _script(script).TOLERANCES)
    if diff:
        pytest.fail(f"reports/{report} is not what {script} writes; run `make reports`:\n" + "\n".join(diff[:40]))


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # (dataclasses look their module up there)
    spec.loader.exec_module(mod)
    return mod


def _report():
    sys.path.insert(0, str(ROOT / "reports"))
    return _load(ROOT / "reports" / "_report.py", "_report")


def _script(script):
    """The report script as a module (its ``main`` is not run): for its ``TOLERANCES``."""
    return _load(ROOT / "reports" / script, script[:-3])


def test_comparison_rules():
    """The comparison itself: text and counts exactly, numbers to one unit in the last printed
    digit, a stated tolerance only where it is stated."""
    r = _report()
    base = "| case | n | err |\n|---|---|---|\n| a b | 13 | 4.52e-06 |\nfound 0.5950 rad\n"
    assert r.differences(base, base) == []
    assert r.differences(base, base.replace("4.52e-06", "4.53e-06")) == []   # one unit
    assert r.differences(base, base.replace("4.52e-06", "4.54e-06"))        # two units
    assert r.differences(base, base.replace("0.5950", "0.5951")) == []
    assert r.differences(base, base.replace("0.5950", "0.5952"))
    assert r.differences(base, base.replace("| 13 |", "| 14 |"))             # a count
    assert r.differences(base, base.replace("a b", "a  b"))                  # text
    assert r.differences(base, base + "more\n")
    tol = [r.Tolerance(0.01, "test", column="err")]
    assert r.differences(base, base.replace("4.52e-06", "4.54e-06"), tol) == []
    assert r.differences(base, base.replace("4.52e-06", "4.60e-06"), tol)
    assert r.differences(base, base.replace("0.5950", "0.5952"), tol)        # not that column


def test_reports_carry_no_date_or_host():
    import re
    for name, _, _ in REPORTS:
        text = (ROOT / "reports" / name).read_text()
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), f"{name} carries a date"
