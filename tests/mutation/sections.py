"""tests/MUTATION.md has one marked section per writer, so the two mutation runs compose: each
script replaces only the text between its own markers and leaves the rest of the file alone."""
from __future__ import annotations

from pathlib import Path

MUTATION_MD = Path(__file__).resolve().parents[1] / "MUTATION.md"
HEADER = ("# Mutation runs\n\n"
          "Two runs, each written by its own script into its own marked section (rerunning one leaves "
          "the other as it is).\n")


def _markers(name: str):
    return f"<!-- begin {name} (written by the script, do not edit) -->", f"<!-- end {name} -->"


def write_section(name: str, body: str, order=("tool", "targeted"), path: Path = MUTATION_MD) -> None:
    """Replace section ``name`` of ``path`` with ``body``; other sections are kept byte for byte.
    A missing section is placed in ``order`` relative to the sections already there."""
    begin, end = _markers(name)
    text = path.read_text() if path.exists() else ""
    block = f"{begin}\n{body.rstrip()}\n{end}\n"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        path.write_text(head + block + tail)
        return
    sections = {}
    for other in order:
        b, e = _markers(other)
        if b in text and e in text:
            sections[other] = b + text.split(b, 1)[1].split(e, 1)[0] + e + "\n"
    sections[name] = block
    out = HEADER + "".join("\n" + sections[n] for n in order if n in sections)
    path.write_text(out)
