"""A section of bench/RESULTS.md, written by its own script: the text from a ``### `` header to the
next one is replaced, or appended when the header is not there yet."""
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"


def write_section(header: str, section: str, path: Path = RESULTS) -> None:
    text = path.read_text()
    if header in text:
        start = text.index(header)
        nxt = text.find("\n### ", start + 1)
        end = len(text) if nxt < 0 else nxt + 1
        text = text[:start] + section + text[end:]
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)
