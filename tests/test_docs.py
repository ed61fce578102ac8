"""The documentation: it builds without warnings, its scenario reference is the rendering of the
schema the parser validates against, it stands on its own, and the template scenario of
``flexlink init`` runs."""
import importlib.util
import json
import re
import subprocess
import sys

import pytest

from conftest import ROOT

DOCS = ROOT / "docs"
INTERNAL = re.compile(r"(MODEL|CONTROL|INTERFACE|CASES|DESIGN)\.md|/work/shared|\.\./shared")


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None,
                    reason="mkdocs / mkdocstrings not installed (pip install '.[docs]')")
def test_mkdocs_build_strict(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert not re.search(r"^WARNING", p.stderr, re.MULTILINE), p.stderr
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    assert "run_scenario" in api and "SimulationResult" in api  # the reference was generated


def test_reference_tables_are_the_schema_rendering():
    """Every table of docs/scenario.md is the rendering of the schema the parsers validate against
    (keys, types, ranges, units, defaults and meanings); refresh with
    ``python -m flexlink.runtime.app.schema --write-docs``."""
    from flexlink.runtime.app.schema import render_docs
    text = (DOCS / "scenario.md").read_text()
    assert render_docs(text) == text, "docs/scenario.md is stale: python -m flexlink.runtime.app.schema --write-docs"


def test_every_schema_table_is_in_the_reference():
    """Each table the parsers use (every ``Table`` of schema/tables.py, and the sub-tables they hold)
    is marked in the page exactly once, and only those."""
    from flexlink.runtime.app.schema import DOC_TABLES, Table
    from flexlink.runtime.app.schema import tables as T
    from flexlink.runtime.app.schema.docs import markers
    text = (DOCS / "scenario.md").read_text()
    assert sorted(markers(text)) == sorted(DOC_TABLES), "a marker is missing, repeated or unknown"
    declared, todo = [], [v for v in vars(T).values() if isinstance(v, Table)]
    while todo:
        t = todo.pop()
        if not any(t is d for d in declared):
            declared.append(t)
            todo += [k.table for k in t.all_keys() if k.table is not None] + ([t.base] if t.base else [])
    rendered = list(DOC_TABLES.values())
    assert [t.name for t in declared if not any(t is r for r in rendered)] == []
    assert len(declared) == len(rendered) > 20


def test_a_stale_reference_row_is_caught():
    """The comparison sees a default, a range and a key changed by hand in the page."""
    from flexlink.runtime.app.schema import render_docs
    text = (DOCS / "scenario.md").read_text()
    for old, new in (("| `dt` | number > 0 | s | `1e-3` |", "| `dt` | number > 0 | s | `1e-4` |"),
                     ("| `c_fast` | number > 0 |", "| `c_fast` | number ≥ 0 |"),
                     ("| `switch` |", "| `swtch` |")):
        assert old in text, old
        edited = text.replace(old, new, 1)
        assert render_docs(edited) != edited, new


def test_write_docs_command_checks_the_page():
    from flexlink.runtime.app.schema.__main__ import main
    assert main(["--check"]) == 0


def test_docs_and_api_docstrings_stand_alone():
    bad = [f"{p.relative_to(ROOT)}:{i}" for p in sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
           for i, line in enumerate(p.read_text().splitlines(), 1) if INTERNAL.search(line)]
    bad += [f"{p.relative_to(ROOT)}:{i}" for d in ("flexlink.runtime", "flexlink") for p in sorted((ROOT / d).rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if INTERNAL.search(line)]
    assert not bad, "user-facing text points at internal notes:\n" + "\n".join(bad)


def test_init_template_parses_and_runs(tmp_path):
    from flexlink.runtime.app.scenario import load_scenario
    path = tmp_path / "mine.toml"
    cmd = [sys.executable, "-m", "flexlink", "init", str(path)]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    sc = load_scenario(path)
    assert sc.arm.r == 2 and sc.input["type"] == "rigid_inverse_dynamics"
    # the material data in the comments give the numbers in the table
    E, rho, b, h = 70e9, 2700.0, 0.03, 0.008
    assert sc.arm.links[0].EI == pytest.approx(E * b * h**3 / 12, rel=1e-12)
    assert sc.arm.links[0].mass_per_length == pytest.approx(rho * b * h, rel=1e-12)
    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "not overwriting" in again.stderr
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(path), "--out", str(out)],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_time"] == pytest.approx(2.0)
    # it bent, and stayed well inside the assumed-mode range (1.2 cm measured; 10% of the arm's reach is the
    # documented limit of that range)
    assert 1e-4 < summary["max_deviation"] < 0.1 * (0.6 + 0.5)
