"""The documentation: it builds without warnings, its scenario reference lists every key the parser
accepts, it stands on its own, and the template scenario of ``flexlink init`` runs."""
import ast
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


def _sections(text):
    """``{heading: set of keys in the first column of its tables}``, and the headings in order."""
    out, order, current = {}, [], None
    for line in text.splitlines():
        m = re.match(r"#+\s+(.*)", line)
        if m:
            current = m.group(1).strip()
            order.append(current)
            out.setdefault(current, set())
            continue
        m = re.match(r"\|\s*`([A-Za-z_][A-Za-z0-9_]*)`\s*\|", line)
        if m and current is not None:
            out[current].add(m.group(1))
    return out, order


def _controller_keys():
    """Every key the controller parsers accept: the string-set literals of controllers.py (the
    ``allowed`` sets and the ``_check_keys`` arguments)."""
    tree = ast.parse((ROOT / "runtime" / "app" / "controllers.py").read_text())
    keys = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Set) and node.elts and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
            keys |= {e.value for e in node.elts}
    return keys


def missing_keys(text):
    from flexlink.runtime.app.scenario import ARM_KEYS, INPUT_KEYS, LINK_KEYS, SIM_KEYS, TOP_KEYS
    sections, order = _sections(text)
    expect = {"Top level": TOP_KEYS, "`[arm]`": ARM_KEYS, "`[[arm.link]]`": LINK_KEYS,
              "`[simulation]`": SIM_KEYS}
    expect.update({f'`type = "{kind}"`': keys for kind, keys in INPUT_KEYS.items() if keys is not None})
    from flexlink.runtime.app.optimize import OPT_KEYS
    expect["`[optimize]`: motion planning (`flexlink optimize`)"] = OPT_KEYS
    missing = [f"{heading}: {key}" for heading, keys in expect.items()
               for key in sorted(keys - sections.get(heading, set()))]
    closed = [h for h in order if h.startswith("`[input]`: closed loop")]
    if not closed:
        return missing + ["no closed-loop section"]
    tail = set().union(*(sections[h] for h in order[order.index(closed[0]):]))
    missing += [f"closed loop: {k}" for k in sorted(_controller_keys() - tail)]
    return missing


def test_every_scenario_key_is_in_the_reference():
    text = (DOCS / "scenario.md").read_text()
    assert len(_controller_keys()) > 30  # the AST walk found the controller parsers' key sets
    assert missing_keys(text) == []


def test_key_check_sees_a_missing_key():
    text = (DOCS / "scenario.md").read_text().replace("| `switch` |", "| switch |")
    assert '`type = "bang_bang"`: switch' in missing_keys(text)
    text = (DOCS / "scenario.md").read_text().replace("| `c_fast` |", "| c_fast |")
    assert "closed loop: c_fast" in missing_keys(text)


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
