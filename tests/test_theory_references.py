"""Every "§" reference to the theory document names a section that exists in docs/theory.md.

Source comments cite sections as ``theory.md §X.Y``; no file names the document by its
draft name ``physics.md``, which the repository does not ship.  A
citation may continue with further sections (``§8.5, §8.6``, ``§8.1/§8.5``) or a range
(``§6.1–6.2``, ``§8.3-8.4``); every section named, range ends included, must be a heading of
docs/theory.md.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
THEORY = ROOT / "docs" / "theory.md"
THIS_FILE = Path(__file__).resolve()  # holds deliberately dangling examples
SCANNED = ("src", "tests", "examples", "benchmarks", "scripts", "docs")
SUFFIXES = {".py", ".md", ".toml", ".sh", ".txt", ".cfg", ".rst"}

_SECTION = r"\d+(?:\.\d+)*"
_DOCUMENT = r"theory\.md"
# a citation: the document name, then one section and any number of ", §Y" / "/§Y" / "–Y" continuations
CITATION = re.compile(
    _DOCUMENT + r"[ \t]*(?:\n[ \t#*]*)?§[ \t]*(" + _SECTION + r")((?:[ \t]*(?:,[ \t]*§|/[ \t]*§|and[ \t]+§|[–-])[ \t]*"
    + _SECTION + r")*)"
)
_CONTINUATION = re.compile(r"(" + _SECTION + r")")
HEADING = re.compile(r"^#{2,6}[ \t]+(" + _SECTION + r")\.?[ \t]", re.MULTILINE)


def theory_sections(text: str) -> set[str]:
    """Section numbers of the markdown headings ("## 8. ...", "### 8.1 ...")."""
    return set(HEADING.findall(text))


def cited_sections(text: str) -> list[str]:
    """Every section number a text cites, in order (continuations and range ends included)."""
    cited = []
    for match in CITATION.finditer(text):
        cited.append(match.group(1))
        cited.extend(_CONTINUATION.findall(match.group(2)))
    return cited


def _scanned_files():
    yield from sorted(ROOT.glob("*.md"))  # README, BENCHMARKS
    for folder in SCANNED:
        for path in sorted((ROOT / folder).rglob("*")):
            if not path.is_file() or path.suffix not in SUFFIXES or "__pycache__" in path.parts:
                continue
            if path.resolve() not in (THEORY, THIS_FILE):
                yield path


def _all_citations() -> list[tuple[str, int, str]]:
    found = []
    for path in _scanned_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for match in CITATION.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            for section in [match.group(1), *_CONTINUATION.findall(match.group(2))]:
                found.append((str(path.relative_to(ROOT)), line, section))
    return found


def test_parser_on_known_forms():
    text = (
        "(theory.md §8.5, §8.6) and theory.md §6.1–6.2; see theory.md §0. Also\n"
        "theory.md §8.3-8.4): theory.md §8.1/§8.5, theory.md §8.1: 1.31, theory.md\n"
        "§7.2 wrapped; theory.md §11"
    )
    assert cited_sections(text) == ["8.5", "8.6", "6.1", "6.2", "0", "8.3", "8.4", "8.1", "8.5", "8.1", "7.2", "11"]
    doc = "# title\n## 0. Conventions\n### 1.5 Smoothed (S)\n## 12. Decisions\n#### 3.3.1 Deep\n"
    assert theory_sections(doc) == {"0", "1.5", "12", "3.3.1"}


def test_theory_document_has_the_numbered_sections():
    sections = theory_sections(THEORY.read_text(encoding="utf-8"))
    # top-level chapters 0-12 and the sections most cited from the code
    for section in [str(k) for k in range(13)] + ["1.4", "1.5", "3.3", "6.2", "7.1", "7.4", "8.1", "8.6", "9.3"]:
        assert section in sections, f"docs/theory.md has no heading numbered {section}"


def test_every_section_reference_resolves():
    sections = theory_sections(THEORY.read_text(encoding="utf-8"))
    citations = _all_citations()
    assert len(citations) > 100, "the scan found suspiciously few citations: is the pattern broken?"
    dangling = [f"{path}:{line}: §{section}" for path, line, section in citations if section not in sections]
    assert not dangling, "references to sections missing from docs/theory.md:\n" + "\n".join(dangling)


@pytest.mark.parametrize("reference", ["theory.md §13.9", "theory.md §8.1, §8.12"])
def test_a_dangling_reference_is_detected(reference):
    sections = theory_sections(THEORY.read_text(encoding="utf-8"))
    assert any(s not in sections for s in cited_sections(reference))


def test_no_file_cites_the_unshipped_draft():
    draft = "physics" + ".md"
    offenders = [str(p.relative_to(ROOT)) for p in _scanned_files() if draft in p.read_text(encoding="utf-8",
                                                                                         errors="replace")]
    assert not offenders, f"these files cite {draft}, which is not in the repository; cite docs/theory.md: {offenders}"
