"""Build configuration that pyproject.toml cannot state statically (all metadata is there).

The wheel has one top-level package, ``flexlink``.  The repository's top-level pipeline folders
become its sub-packages: ``runtime/`` -> ``flexlink.runtime``, ``codegen/`` -> ``flexlink.codegen``
(their subpackages are found, so new ones are never left out), and the data folders become package
data of ``flexlink.codegen``: ``models/`` -> ``flexlink/codegen/_models``, ``templates/`` ->
``_templates``, ``generated/`` -> ``_generated``; plus the C runtime
``runtime/backends/c/*.{h,c,cdef}`` and the commented scenario ``flexlink init`` writes
(``runtime/app/template.toml``), and ``flexlink/py.typed`` (PEP 561: type checkers read the package's
annotations).  Every data directory whose name could be imported is declared a
package of its own (setuptools warns about data in undeclared importable directories); the others
(``generated/r2_n2-2``) are covered by their parent's patterns.
"""

from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
CODE = {"runtime": "flexlink.runtime", "codegen": "flexlink.codegen"}
DATA = {
    "models": "flexlink.codegen._models",
    "templates": "flexlink.codegen._templates",
    "generated": "flexlink.codegen._generated",
}
FILES = ["*.toml", "*.j2", "MODEL_HASH", "*.h", "*.c", "*.cdef", "*.py"]

packages = ["flexlink"]
package_dir = {"flexlink": "flexlink"}
for folder, root in CODE.items():
    package_dir[root] = folder
    packages += [root] + [f"{root}.{p}" for p in find_packages(where=str(HERE / folder))]
package_data = {
    "flexlink": ["py.typed"],  # PEP 561: the package's annotations are its public types
    "flexlink.runtime.backends.c": ["*.h", "*.c", "*.cdef"],
    "flexlink.runtime.app": ["template.toml"],
}
packages.append("flexlink.runtime.backends.c")
for folder, root in DATA.items():
    base = HERE / folder
    dirs = [base] + sorted(p for p in base.rglob("*") if p.is_dir() and p.name != "__pycache__")
    for d in dirs:
        parts = d.relative_to(base).parts
        if not all(part.isidentifier() for part in parts):
            continue  # e.g. generated/r2_n2-2: its files are patterns of the parent package
        name = ".".join((root, *parts))
        packages.append(name)
        package_dir[name] = d.relative_to(HERE).as_posix()
        subdirs = [c.name for c in d.iterdir() if c.is_dir() and not c.name.isidentifier()]
        package_data[name] = FILES + [f"{s}/{f}" for s in subdirs for f in FILES]

setup(packages=packages, package_dir=package_dir, package_data=package_data)
