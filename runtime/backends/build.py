"""Compile C sources through cffi (API mode) into an on-disk cache keyed by content.

The key hashes the sources, the cdef, the compiler (its ``--version`` line), the flags, the build
variables of the environment (``BUILD_ENV``) and the Python ABI, so any change rebuilds and nothing stale is ever loaded.  Builds run in a private temporary
directory and the finished extension is moved into place with an atomic rename, under an advisory
file lock: several processes asking for the same library at once build it once and all load the
same file.

Each entry is verified before it is loaded: ``<module>.ok``, written last, records the key and the
SHA-256 of the finished extension; an entry whose record is missing or does not match (zero bytes,
truncated, corrupted, foreign) is rebuilt under the lock and never loaded.  An unusable cache
directory (read-only, not a directory) raises ``CacheUnavailable`` with one line.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from types import ModuleType

__all__ = [
    "FLAGS",
    "BuildError",
    "CacheUnavailable",
    "CompilerNotFound",
    "Say",
    "build_cache_dir",
    "build_extension",
    "compiler",
    "file_digest",
    "require_cache",
    "require_compiler",
]

# -g0: no debug information in generated code (Python's own CFLAGS carry -g; it only adds compile time);
# -Werror=implicit-function-declaration: a function called without a declaration in scope (cffi's stub
# calls every function of the cdef through the model's header) is an error here, as in newer compilers,
# instead of a warning lost in a build log (the recursive path's inverse dynamics once was one)
FLAGS = ("-O2", "-std=c99", "-fno-math-errno", "-g0", "-Werror=implicit-function-declaration")

# a sink for one-line progress messages ("compiling ...")
Say = Callable[[str], None]


# environment variables distutils adds to the compile and link lines (customize_compiler): part of
# the key, or a build with CFLAGS=-DX would be loaded later without it
BUILD_ENV = ("CC", "CFLAGS", "CPPFLAGS", "LDFLAGS", "LDSHARED", "CCSHARED", "AR", "ARFLAGS")


class CompilerNotFound(RuntimeError):
    """No working C compiler: the compiled backend is unavailable (use the numeric path)."""


class BuildError(RuntimeError):
    """The C compiler rejected generated code (a bug: the message carries the compiler output)."""


class CacheUnavailable(BuildError):
    """The compile cache directory cannot be created or written (the numeric path still works)."""


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def require_cache() -> Path:
    """The build cache directory, created and checked writable; ``CacheUnavailable`` otherwise."""
    root = build_cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=root, prefix=".probe-"):
            pass
    except OSError as exc:
        raise CacheUnavailable(
            f"the compile cache {str(root)!r} is not usable ({exc.strerror or exc}); set FLEXLINK_CACHE "
            "to a writable directory"
        ) from None
    return root


def _entry_ok(target: Path, record: Path, key: str) -> bool:
    """Whether a cache entry is complete and is what ``key`` was built into (checked before loading)."""
    try:
        want_key, want_digest = record.read_text().split()
        return want_key == key and target.is_file() and file_digest(target) == want_digest
    except (OSError, ValueError):
        return False


def build_cache_dir() -> Path:
    """Where compiled extensions are cached (``codegen.hashes.cache_root()/build``)."""
    from flexlink.codegen.hashes import cache_root

    return cache_root() / "build"


@cache
def _compiler_identity(cc: str) -> str:
    exe = shlex.split(cc)[0]
    if shutil.which(exe) is None:
        raise CompilerNotFound(
            f"no C compiler found (looked for {exe!r}; set CC to choose another). Install one "
            "(Debian/Ubuntu: apt install gcc) or run with --backend numeric."
        )
    try:
        out = subprocess.run([*shlex.split(cc), "--version"], capture_output=True, text=True, timeout=30, check=False)
    except OSError as exc:
        raise CompilerNotFound(f"the C compiler {exe!r} does not run: {exc}") from exc
    return (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else exe


def compiler() -> str:
    """The compiler distutils/setuptools will use (``$CC`` or Python's build configuration)."""
    return os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"


def require_compiler() -> str:
    """The C compiler's ``--version`` line; raises ``CompilerNotFound`` when there is none."""
    return _compiler_identity(compiler())


def build_extension(
    label: str,
    sources: dict[str, str],
    cdef: str,
    header: str,
    flags: Sequence[str] = FLAGS,
    say: Say | None = None,
) -> ModuleType:
    """Build (or load from the cache) a cffi extension; returns the imported module (``.ffi``, ``.lib``).

    ``sources`` maps file names to text (``.c`` files are compiled, the others are headers beside
    them); ``header`` is the file the cffi stub includes.
    """
    cc = compiler()
    ident = _compiler_identity(cc)
    h = hashlib.sha256()
    for part in (
        label,
        cdef,
        header,
        cc,
        ident,
        " ".join(flags),
        sys.implementation.cache_tag,
        sysconfig.get_config_var("EXT_SUFFIX") or "",
        sysconfig.get_config_var("CFLAGS") or "",
        *(f"{v}={os.environ.get(v, '')}" for v in BUILD_ENV),
    ):
        h.update(part.encode())
        h.update(b"\0")
    for name in sorted(sources):
        h.update(name.encode())
        h.update(sources[name].encode())
    key = h.hexdigest()[:20]
    modname = f"_flexlink_{label}_{key}"
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    if modname in sys.modules:
        return sys.modules[modname]
    root = require_cache()
    target = root / f"{modname}{suffix}"
    record = root / f"{modname}.ok"
    for attempt in range(2):  # a second build only if the first one's file cannot be imported
        if attempt or not _entry_ok(target, record, key):
            with file_lock(root / f"{modname}.lock"):
                if attempt or not _entry_ok(target, record, key):  # another process may have built it
                    if say:
                        broken = target.exists() or record.exists()
                        why = " (the cache entry's build record is missing or does not match)" if broken else ""
                        say(f"compiling {label} ({cc}, {' '.join(flags)}){why}")
                    _build(modname, sources, cdef, header, flags, root, target)
                    tmp = record.with_name(f".{record.name}.{os.getpid()}")
                    tmp.write_text(f"{key} {file_digest(target)}\n")
                    os.replace(tmp, record)  # written last: the entry counts only once this exists
        try:
            return _import(modname, target)
        except ImportError as exc:
            if attempt:
                raise BuildError(f"the freshly built {target.name} cannot be loaded ({exc})") from exc
    raise AssertionError("unreachable")


def _compile_objects(paths, include_dir: Path, flags, out_dir: Path):
    """Compile C files to objects in parallel (one compiler process per file, as many at once as
    there are CPUs), with the compiler and options distutils gives cffi's own compile; object paths."""
    from concurrent.futures import ThreadPoolExecutor
    from distutils.ccompiler import new_compiler
    from distutils.sysconfig import customize_compiler

    import setuptools  # noqa: F401  (first: distutils is then setuptools' copy, which cffi's build uses)

    def one(path):
        cc = new_compiler()  # one per thread: a compiler object keeps state between calls
        customize_compiler(cc)
        return cc.compile(
            [str(path)],
            output_dir=str(out_dir / path.stem),
            include_dirs=[str(include_dir)],
            extra_postargs=list(flags),
        )[0]

    with ThreadPoolExecutor(max_workers=max(1, min(len(paths), os.cpu_count() or 1))) as pool:
        return list(pool.map(one, paths))


def _build(modname, sources, cdef, header, flags, root: Path, target: Path):
    import cffi

    with tempfile.TemporaryDirectory(dir=root, prefix=f".{modname}-") as tmpname:
        tmp = Path(tmpname)
        for name, text in sources.items():
            (tmp / name).write_text(text)
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        try:
            # the sources' translation units in parallel (a big model is split into several), then
            # cffi's own stub, linked with their objects
            objects = _compile_objects(
                [tmp / n for n in sorted(sources) if n.endswith(".c")], tmp, flags, tmp / "objects"
            )
            ffi.set_source(
                modname,
                f'#include "{header}"',
                extra_objects=objects,
                include_dirs=[str(tmp)],
                extra_compile_args=list(flags),
                # pthread: the batches on several threads (flexlink_runtime.c); in libc on glibc >= 2.34
                libraries=["m"] if sys.platform == "win32" else ["m", "pthread"],
            )
            built = ffi.compile(tmpdir=str(tmp), verbose=False)
        except Exception as exc:  # distutils' CompileError and friends
            raise BuildError(f"building {modname} failed: {exc}") from exc
        (root / f"{modname}.ok").unlink(missing_ok=True)  # the old file's record is void from here on
        os.replace(built, target)  # atomic: readers see the old state or the whole file


class file_lock:
    """An exclusive advisory lock on ``path`` (created if missing) for the ``with`` block."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        self.fh = open(self.path, "a+")
        try:
            import fcntl

            fcntl.flock(self.fh, fcntl.LOCK_EX)
        except ImportError:  # no advisory locks here: the atomic rename still keeps readers safe
            pass
        return self

    def __exit__(self, *exc):
        self.fh.close()  # closing releases the lock
        return False


def _import(modname: str, path: Path) -> ModuleType:
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path} is not a loadable extension module")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sys.modules[modname] = mod
    return mod
