"""A section of bench/RESULTS.md, written by its own script: the text from a header to the next
``## `` or ``### `` one is replaced, or appended when the header is not there yet."""
import re
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"


def write_section(header: str, section: str, path: Path = RESULTS) -> None:
    """The section of ``path`` from ``header`` to the next ``## `` or ``### `` header replaced by
    ``section`` (appended when ``header`` is not there yet)."""
    text = path.read_text()
    if header in text:
        start = text.index(header)
        m = re.compile(r"^#{2,3} ", re.M).search(text, start + len(header))
        text = text[:start] + section + (text[m.start() :] if m else "")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)
