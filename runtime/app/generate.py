"""``flexlink generate``: the model files (``models/*.toml``) checked, then ``generated/`` re-emitted
by the symbolic derivation (``flexlink.codegen.generate``)."""

from __future__ import annotations

from pathlib import Path

from .errors import UsageError

__all__ = ["check_model_file", "cli_generate"]


def cli_generate(args) -> int:
    """``flexlink generate [MODELS...]``: each named model file checked, then ``generated/`` re-emitted."""
    from flexlink.codegen.generate import generate_main

    for m in args.models:
        p = Path(m)
        if not p.is_file():
            raise UsageError(f"generate: no such model file {m!r} (model files are models/*.toml)")
        check_model_file(p)
    return generate_main(args.models, check=args.check, force=args.force)


def check_model_file(p: Path) -> None:
    """A models/*.toml file: ``modes = [n1, ...]`` (whole numbers within the limits), ``gravity`` a bool."""
    from ..model.limits import check_size
    from ..scenario.parse import ScenarioError, tomllib

    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"generate: cannot read {str(p)!r} as UTF-8 text ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"generate: {p.name} is not valid TOML ({exc})") from None
    except RecursionError:
        raise UsageError(f"generate: {p.name} nests too deeply to be a model file") from None
    unknown = sorted(set(raw) - {"modes", "gravity", "geometric_stiffening"})
    if unknown:
        raise UsageError(f"{p.name}: {unknown[0]}: unknown key (allowed: geometric_stiffening, gravity, modes)")
    modes = raw.get("modes")
    if (
        not isinstance(modes, list)
        or not modes
        or any(isinstance(n, bool) or not isinstance(n, int) or n < 0 for n in modes)
    ):
        raise UsageError(f"{p.name}: modes: must be a list of whole numbers >= 0, one per link, got {modes!r}")
    if not isinstance(raw.get("gravity", False), bool):
        raise UsageError(f"{p.name}: gravity: must be true or false, got {raw['gravity']!r}")
    try:
        check_size(f"{p.name}: modes", "links", len(modes))
        for n in modes:
            check_size(f"{p.name}: modes", "modes_per_link", n)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
