"""The documentation: it builds without warnings, its scenario reference is the rendering of the
schema the parser validates against, it stands on its own, and the template scenario of
``flexlink init`` runs."""
import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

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
    ``python -m flexlink.runtime.schema --write-docs``."""
    from flexlink.runtime.schema import render_docs
    text = (DOCS / "scenario.md").read_text()
    assert render_docs(text) == text, "docs/scenario.md is stale: python -m flexlink.runtime.schema --write-docs"


def test_every_schema_table_is_in_the_reference():
    """Each table the parsers use (every ``Table`` of schema/tables.py, and the sub-tables they hold)
    is marked in the page exactly once, and only those."""
    from flexlink.runtime.schema import DOC_TABLES, Table
    from flexlink.runtime.schema import tables as T
    from flexlink.runtime.schema.docs import markers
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
    from flexlink.runtime.schema import render_docs
    text = (DOCS / "scenario.md").read_text()
    for old, new in (("| `dt` | number > 0 | s | `1e-3` |", "| `dt` | number > 0 | s | `1e-4` |"),
                     ("| `c_fast` | number > 0 |", "| `c_fast` | number ≥ 0 |"),
                     ("| `switch` |", "| `swtch` |")):
        assert old in text, old
        edited = text.replace(old, new, 1)
        assert render_docs(edited) != edited, new


def test_write_docs_command_checks_the_page():
    from flexlink.runtime.schema.__main__ import main
    assert main(["--check"]) == 0


def test_docs_and_api_docstrings_stand_alone():
    bad = [f"{p.relative_to(ROOT)}:{i}" for p in sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
           for i, line in enumerate(p.read_text().splitlines(), 1) if INTERNAL.search(line)]
    bad += [f"{p.relative_to(ROOT)}:{i}" for d in ("flexlink.runtime", "flexlink") for p in sorted((ROOT / d).rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if INTERNAL.search(line)]
    assert not bad, "user-facing text points at internal notes:\n" + "\n".join(bad)


def test_init_template_parses_and_runs(tmp_path):
    from flexlink.runtime.scenario.parse import load_scenario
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


# --- every document a source file cites is in the repository -------------------------------------------------

# where the project's source lives (the folders a reader follows a citation from), and which files in them are text
SOURCE_DIRS = ("codegen", "runtime", "templates", "flexlink", "tests", "bench", "examples")
SOURCE_SUFFIXES = {".py", ".j2", ".c", ".h", ".cdef", ".toml", ".txt", ".sh", ".cfg", ""}
# a cited document: a path-like token ending in .md (``docs/derivation.md``, ``bench/RESULTS.md``,
# ``MUTATION.md``) or any path under docs/ (``docs/figures/ch2_ex3.gif``).  A name character must
# come right before ``.md``, so globs (``*.md``), f-string holes (``{name}.md``) and escaped regexes
# do not count.
DOC_REF = re.compile(r"(?<![A-Za-z0-9_./-])(?:[A-Za-z0-9_./-]*[A-Za-z0-9_]\.md|docs/[A-Za-z0-9_][A-Za-z0-9_./-]*)")
# notes outside the repository that nothing in it may name (spelled in pieces so that this file does not
# name them itself)
PRIVATE = re.compile("|".join([r"\b(?:MODEL|INTERFACE|CONTROL|CASES|DESIGN)\.md\b", r"\.\./" + "shared"]))


def source_files(root=ROOT):
    """The text files of SOURCE_DIRS and reports/*.py, each once (flexlink/runtime and flexlink/codegen
    are symbolic links to runtime/ and codegen/: not followed)."""
    files = [p for p in sorted((root / "reports").glob("*.py"))]
    for d in SOURCE_DIRS:
        for top, dirs, names in os.walk(root / d):
            dirs[:] = sorted(x for x in dirs if x not in ("__pycache__", ".pytest_cache"))
            files += [Path(top) / n for n in sorted(names) if Path(n).suffix in SOURCE_SUFFIXES]
    return [p for p in files if not p.is_symlink()]


def cited_documents(text):
    """The document paths ``text`` cites, trailing sentence punctuation removed."""
    return sorted({m.group(0).rstrip("./") for m in DOC_REF.finditer(text)} - {"docs"})


SKIP_DIRS = {".git", ".venv", "site", "out", "build", "__pycache__", ".pytest_cache"}


def repository_names(root=ROOT):
    """The file names anywhere in the repository (its build and output folders aside)."""
    names = set()
    for top, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        names.update(files)
    return names


def resolves(ref, path, root=ROOT, names=None):
    """Whether ``ref``, cited in the file ``path``, names a file of the repository: a path is taken from
    the repository's root or from the citing file's folder; a bare name (``MUTATION.md``, ``ch3.md``)
    must be the name of some file in the repository (``names``: ``repository_names(root)``)."""
    if "/" not in ref:
        return ref in (repository_names(root) if names is None else names)
    for base in (path.parent, root):
        target = (base / ref).resolve()
        if target.is_file() and target.is_relative_to(root.resolve()):
            return True
    return False


def bad_citations(root=ROOT):
    """``file:line: reference`` for each cited document that is not in the repository, and for each
    naming of the private notes."""
    bad, names = [], repository_names(root)
    for p in source_files(root):
        try:
            text = p.read_text()
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            where = f"{p.relative_to(root)}:{i}"
            bad += [f"{where}: {ref} (no such file)" for ref in cited_documents(line) if not resolves(ref, p, root, names)]
            bad += [f"{where}: {m.group(0)} (outside the repository)" for m in PRIVATE.finditer(line)]
    return bad


def test_every_cited_document_is_in_the_repository():
    files = source_files()
    # the walk saw the source (the layers and the codegen modules, the templates, the tests, the reports) and
    # found citations to check: a checker that finds nothing would pass trivially
    assert {"codegen/sflmb.py", "runtime/app/cli.py", "templates/c/model.c.j2", "reports/_report.py",
            "tests/test_docs.py"} <= {str(p.relative_to(ROOT)) for p in files}
    cited = {ref for p in files for ref in cited_documents(p.read_text(errors="replace"))}
    assert {"docs/derivation.md", "bench/RESULTS.md", "docs/limits.md"} <= cited
    assert bad_citations() == []


def _planted(text):
    """The planted references, written with ``DOCS/`` and ``@md`` so that this file does not cite them."""
    return text.replace("DOCS/", "docs/").replace("@md", ".md").replace("PARENT/", "../")


def test_citation_check_sees_a_planted_bad_reference(tmp_path):
    """The checker on a small tree with planted references: a missing document, a docs/ path to nothing, a
    bare name no file has, the private notes and the folder beside the checkout are reported; the good
    citations (a path from the root, a bare name some file has) and the non-citations are not."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "derivation.md").write_text("# Derivation\n")
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "RESULTS.md").write_text("results\n")
    (tmp_path / "codegen").mkdir()
    planted = tmp_path / "codegen" / "planted.py"
    planted.write_text(_planted(
        '"""The SFLMB terms (DOCS/derivation@md, section 3); timings in bench/RESULTS@md (RESULTS@md)."""\n'
        "# the chain (DOCS/derivaton@md, section 4)\n"
        "# figures in DOCS/figures/none.png.\n"
        "# the plant model (MODEL@md section 2); see NOWHERE@md\n"
        "# read PARENT/shared/spec/notes.txt\n"
        "# glob('*@md'), f'{name}@md' and re.compile(r'NOTES\\@md') cite nothing\n"
    ))
    assert bad_citations(tmp_path) == [_planted(line) for line in (
        "codegen/planted.py:2: DOCS/derivaton@md (no such file)",
        "codegen/planted.py:3: DOCS/figures/none.png (no such file)",
        "codegen/planted.py:4: MODEL@md (no such file)",
        "codegen/planted.py:4: NOWHERE@md (no such file)",
        "codegen/planted.py:4: MODEL@md (outside the repository)",
        "codegen/planted.py:5: PARENT/shared (outside the repository)",
    )]
    # once the documents exist, the same file passes
    (tmp_path / "docs" / _planted("derivaton@md")).write_text("x\n")
    (tmp_path / "docs" / "figures").mkdir()
    (tmp_path / "docs" / "figures" / "none.png").write_bytes(b"")
    (tmp_path / _planted("NOWHERE@md")).write_text("x\n")
    assert bad_citations(tmp_path) == [_planted(line) for line in (
        "codegen/planted.py:4: MODEL@md (no such file)",
        "codegen/planted.py:4: MODEL@md (outside the repository)",
        "codegen/planted.py:5: PARENT/shared (outside the repository)",
    )]


# --- the README's examples are the real ones ------------------------------------------------------------------


def _readme_blocks(lang):
    return re.findall(rf"^```{lang}\n(.*?)^```", (ROOT / "README.md").read_text(), re.MULTILINE | re.DOTALL)


def test_readme_commands_and_scenario():
    """The two commands CI and users read are there verbatim, and the README's scenario is the shipped
    ch2 Example 3 (shortened: every key it shows has the file's value)."""
    import tomllib

    text = (ROOT / "README.md").read_text()
    assert "\n    make demo     #" in text and "\n    make test     #" in text
    (block,) = _readme_blocks("toml")
    shown = tomllib.loads(block)
    shipped = tomllib.loads((ROOT / "scenarios" / "ch2_ex3.toml").read_text())

    def subset(a, b, where):
        if isinstance(a, dict):
            assert isinstance(b, dict), where
            for k, v in a.items():
                assert k in b, f"{where}.{k}"
                subset(v, b[k], f"{where}.{k}")
        elif isinstance(a, list) and a and isinstance(a[0], dict):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b)):
                subset(x, y, f"{where}[{i}]")
        else:
            assert a == b, where

    subset(shown, shipped, "scenario")
    assert set(shown) == {"arm", "input", "simulation"}


@pytest.mark.slow
def test_readme_python_snippet_runs(tmp_path):
    """The README's Python snippet runs from the checkout's root and prints what its comment says (the
    comment gives the maximum deviation to 3 decimals, so that is the comparison's precision)."""
    (block,) = _readme_blocks("python")
    script = tmp_path / "snippet.py"
    script.write_text(block)
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, str(script)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert p.returncode == 0, p.stdout + p.stderr
    comment = re.search(r"# ([0-9.]+) \(m\)", block).group(1)
    assert float(p.stdout.split()[-1]) == float(comment)
