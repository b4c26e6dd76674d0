"""Every design reference in the repository points at a section docs/design.md has.

References are written "docs/design.md §N" (or "§N, §M", "§N-M"); the original brief's bare
"DESIGN §N" form pointed at a document a clone does not have, so it is refused outright.
"""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "docs" / "design.md"
SCANNED = ("harness", "plugins", "tests", "benchmarks", "docs", "examples", "scenarios", "tools")
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".json", ".html"}

SECTION = re.compile(r"^## (\d+)\. \S", re.MULTILINE)
# "docs/design.md §5", "docs/design.md §5, §8", "docs/design.md §2-3"
REFERENCE = re.compile(r"design\.md\s*((?:§\s*\d+(?:\s*[-–]\s*\d+)?(?:\s*(?:,|and)\s*)?)+)")
NUMBER = re.compile(r"§\s*(\d+)(?:\s*[-–]\s*(\d+))?")
BARE = re.compile(r"(?<![/\w.])DESIGN(?:\.md)?\s*§")


def _files():
    yield REPO / "README.md"
    for top in SCANNED:
        for path in (REPO / top).rglob("*"):
            if path.suffix in SUFFIXES and path.is_file() and "__pycache__" not in path.parts:
                yield path


def _sections() -> set[int]:
    return {int(n) for n in SECTION.findall(DESIGN.read_text(encoding="utf-8"))}


def test_design_has_numbered_sections():
    sections = _sections()
    assert sections == set(range(1, max(sections) + 1)), f"sections must be numbered 1..N, got {sorted(sections)}"
    assert "## 9. The cost and collision rules" in DESIGN.read_text(encoding="utf-8")


def test_every_design_reference_resolves():
    sections = _sections()
    bad = []
    for path in _files():
        if path == Path(__file__):
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), 1):
            where = f"{path.relative_to(REPO)}:{lineno}"
            if BARE.search(line):
                bad.append(f"{where}: 'DESIGN §' points at no file; write 'docs/design.md §N'")
            for ref in REFERENCE.finditer(line):
                for lo, hi in NUMBER.findall(ref.group(1)):
                    missing = [n for n in range(int(lo), int(hi or lo) + 1) if n not in sections]
                    if missing:
                        bad.append(f"{where}: docs/design.md has no §{missing[0]}")
    assert not bad, "\n".join(bad)
