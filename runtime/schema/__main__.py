"""``python -m flexlink.runtime.schema --write-docs``: re-render the reference tables of
docs/scenario.md from the schema (``--check``: exit 1 if the page is not up to date)."""

from __future__ import annotations

import argparse
import sys

from .docs import DOC_PAGE, render_docs


def main(argv: list[str] | None = None) -> int:
    """Write (or check) the rendered tables of docs/scenario.md."""
    p = argparse.ArgumentParser(prog="python -m flexlink.runtime.schema", description=__doc__)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write-docs", action="store_true", help="rewrite the tables of docs/scenario.md")
    g.add_argument("--check", action="store_true", help="exit 1 if docs/scenario.md is not the rendering")
    args = p.parse_args(argv)
    text = DOC_PAGE.read_text(encoding="utf-8")
    new = render_docs(text)
    if args.check:
        if new != text:
            print(f"{DOC_PAGE}: the tables differ from the schema; run with --write-docs", file=sys.stderr)
            return 1
        return 0
    if new != text:
        DOC_PAGE.write_text(new, encoding="utf-8")
        print(f"wrote {DOC_PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
