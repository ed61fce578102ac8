"""The two mutation-run writers (tests/mutation/run_mutants.py, run_tool.py) own one marked section
of tests/MUTATION.md each: rewriting one leaves the other byte for byte."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "mutation"))
from sections import write_section  # noqa: E402


def test_each_writer_replaces_only_its_own_section(tmp_path):
    md = tmp_path / "MUTATION.md"
    write_section("targeted", "## T\n\nfirst targeted", path=md)
    write_section("tool", "## C\n\nfirst tool", path=md)
    text = md.read_text()
    assert text.index("first tool") < text.index("first targeted")  # the tool section first
    targeted = text[text.index("<!-- begin targeted"):]
    write_section("tool", "## C\n\nsecond tool | table", path=md)
    text = md.read_text()
    assert "first tool" not in text and "second tool | table" in text
    assert text.endswith(targeted)  # untouched, byte for byte
    tool = text[:text.index("<!-- begin targeted")]
    write_section("targeted", "## T\n\nsecond targeted", path=md)
    assert md.read_text().startswith(tool) and "first targeted" not in md.read_text()


def test_the_committed_file_has_both_sections():
    text = (Path(__file__).resolve().parent / "MUTATION.md").read_text()
    for name in ("tool", "targeted"):
        assert f"<!-- begin {name} " in text and f"<!-- end {name} -->" in text
