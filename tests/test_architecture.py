"""The layers of runtime/ import one way, and nothing imports in a circle.

Layers, bottom to top: model < {schema, backends} < sim < {control, verify, identify, plan, studies} < view
< scenario < {app, envs}. `codegen/` (the symbolic
derivation) never imports `runtime/`. `control` and `verify` stand side by side and do not import each
other: the verification layer holds independent oracles (the FE model, the numpy twin of the closed
loop), which must not reuse the code they check. The package facade `runtime/__init__.py` and
`runtime/__main__.py` sit above everything.
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Each layer's floor, and why it stands there:
LAYER = {
    "model": 0,  # arms, modes, the numeric model, limits: imports nothing of runtime/
    # the scenario schema (each key's type, unit, default, range, meaning; one validator; the docs'
    # tables): declarations over the model's dataclasses and limits, nothing that runs
    "schema": 1,
    "backends": 1,  # the generated models compiled (cffi) or on CasADi
    "sim": 2,  # open-loop simulation on either backend
    "control": 3,  # IMC / RLC, output redefinition, the exported controller
    "verify": 3,  # independent oracles (FE, numpy twins): they must not reuse what they check
    # identification: the model, the CasADi backend, the build cache; nothing of the controllers or the
    # FE oracles; it takes a parsed scenario (reading the scenario file, the CLI, writing the outputs and
    # the plot are app's)
    "identify": 3,
    # motion planning: the problem, its RK4 and Radau transcriptions, warm starts, the rigid baseline and
    # the replay through the plant (sim); parsing [optimize] and writing the outputs are the scenario layer's
    "plan": 3,
    # grids and Monte Carlo: dotted paths on plain dicts, the cases, their execution on Dask, the result
    # table; the scenario layer passes the functions that check and run one case
    "studies": 3,
    # what a person looks at: the figures (PNG), geometry.json, the HTML viewer and the GIF, drawn from
    # arrays, a run's files and the model's geometry; nothing here parses or runs a scenario, so the
    # floor that writes a run's directory calls down into it
    "view": 4,
    # a scenario from its TOML to a run: parsing against the schema, the controller registry, the
    # whole-file guards, run_scenario / Run, flexlink.simulate, [optimize] and the cases of a sweep.
    # Run.write writes the run's files (output.py: the CSV and summary.json writers, beside it because a
    # library run writes its directory without the command line; the figures it asks view for)
    "scenario": 5,
    # the command line: argparse, the commands, one-line errors and exit codes, the atomic --out
    # directory, and the commands' thin halves (sweep's output directory, identify, export, generate)
    "app": 6,
    # Gymnasium environments, built from a scenario file validated as every command does (the scenario
    # layer's guards); beside app, and neither imports the other
    "envs": 6,
}


def _module_name(path: Path) -> str:
    """The installed name: runtime/model/arm.py -> flexlink.runtime.model.arm."""
    parts = ["flexlink", *path.relative_to(ROOT).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path):
    """Absolute names of the project modules ``path`` imports (top level and inside functions)."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            # ``from pkg import mod`` may name a submodule
            names = [stem] + [f"{stem}.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            if n and n.split(".")[:2] in (["flexlink", "runtime"], ["flexlink", "codegen"]):
                yield n


def _graph():
    files = [p for d in ("runtime", "codegen") for p in (ROOT / d).rglob("*.py")]
    modules = {_module_name(p): p for p in files}
    graph = {}
    for name, p in modules.items():
        deps = set()
        for n in _imports(p):
            while n and n not in modules:  # ``from flexlink.runtime.model.arm import Arm`` -> the module
                n = n.rpartition(".")[0]
            if n and n != name and not (modules[n].name == "__init__.py" and name.startswith(n + ".")):
                deps.add(n)
        graph[name] = deps
    return graph


def _layer(mod: str):
    parts = mod.split(".")[1:]  # without the leading "flexlink"
    if parts[0] == "codegen":
        return "codegen"
    return parts[1] if len(parts) > 1 and parts[1] in LAYER else None


def test_no_upward_or_sideways_imports():
    bad = []
    for mod, deps in _graph().items():
        lm = _layer(mod)
        for d in deps:
            ld = _layer(d)
            if lm == "codegen":
                if ld != "codegen":
                    bad.append(f"{mod} -> {d} (codegen/ never imports runtime/)")
            elif lm in LAYER and ld in LAYER:
                if LAYER[ld] > LAYER[lm] or (LAYER[ld] == LAYER[lm] and ld != lm):
                    bad.append(f"{mod} ({lm}) -> {d} ({ld})")
            elif lm in LAYER and ld is None and d.startswith("flexlink.runtime"):
                bad.append(f"{mod} ({lm}) -> {d} (the package facade is above every layer)")
    assert not bad, "imports against the layers:\n" + "\n".join(sorted(bad))


def test_no_import_cycles():
    graph = _graph()
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_checker_sees_a_planted_upward_import(tmp_path, monkeypatch):
    """The walk is not vacuous: an upward import planted in a copy of the model layer is reported."""
    import shutil
    for d in ("runtime", "codegen"):
        shutil.copytree(ROOT / d, tmp_path / d)
    planted = tmp_path / "runtime" / "model" / "arm.py"
    planted.write_text(planted.read_text() + "\nfrom ..scenario.parse import ScenarioError\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    try:
        test_no_upward_or_sideways_imports()
    except AssertionError as exc:
        assert "flexlink.runtime.model.arm (model) -> flexlink.runtime.scenario.parse (scenario)" in str(exc)
    else:
        raise AssertionError("the planted upward import was not reported")
