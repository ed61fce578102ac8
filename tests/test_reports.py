"""Every report is its script's output: regenerate each into a temporary directory and compare the
markdown with the committed file byte for byte (`make reports` writes them in place).

The figures are regenerated too but not compared: PNG bytes depend on the matplotlib and freetype
builds, the numbers they show are in the markdown.
"""
import os
import subprocess
import sys

import pytest

from conftest import ROOT

# the report, its script, and whether it is slow (not in `make test-fast`)
REPORTS = [("ch3.md", "reproduce_ch3.py", False), ("ch2_ch3.md", "reproduce_ch2_ch3.py", True),
           ("ch4_ch6.md", "reproduce_ch4_ch6.py", True), ("fe.md", "reproduce_fe.py", True),
           ("spin_up.md", "reproduce_spin_up.py", True), ("robustness.md", "reproduce_robustness.py", True),
           ("sampled.md", "reproduce_sampled.py", True)]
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
    if fresh != committed:
        import difflib
        diff = "".join(list(difflib.unified_diff(committed.splitlines(True), fresh.splitlines(True),
                                                 "committed", "regenerated"))[:80])
        pytest.fail(f"reports/{report} is not what {script} writes; run `make reports`:\n{diff}")
