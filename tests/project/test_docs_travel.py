"""The docs travel with the repository: no file cites a document that exists only outside it,
and every ``docs/paper.md §N`` citation names a section that docs/paper.md has.

Files are those git knows (tracked, plus new files not ignored), read as text when their
suffix or name says they are text. The forbidden names are spelled in pieces below so that
this file does not match itself.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "docs" / "paper.md"
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".yml", ".yaml", ".sh", ".h", ".cpp", ".tex"}
TEXT_NAMES = {"Makefile"}
# Documents kept outside the repository, which a clone does not have.
FORBIDDEN = ("PAPER" + "_FACTS", "../" + "shared/", "CAPTURE" + "_FORMAT.md", "STYLE" + ".md", "DEPENDENCY" + "_NOTES")
SECTION = r"\d+(?:\.\d+)?"
# "docs/paper.md §3", "docs/paper.md §7.2", "docs/paper.md §1-4", "docs/paper.md, §5".
CITATION = re.compile(rf"docs/paper\.md,?\s*§\s*({SECTION})(?:\s*[-–]\s*({SECTION}))?")
# "## 3. Corrections ...", "### 7.2 Scaffold-GS ...".
HEADING = re.compile(rf"^#{{2,4}}\s+({SECTION})\.?\s", re.MULTILINE)


def _text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "-C", str(REPO), "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                             check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    files = []
    for rel in sorted(set(filter(None, out.split("\0")))):
        path = REPO / rel
        in_ci = rel.startswith(".ci/")
        if (path.suffix in TEXT_SUFFIXES or path.name in TEXT_NAMES or in_ci) and path.is_file():
            files.append(path)
    return files


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8", errors="replace").splitlines()


def _paper_sections() -> set[str]:
    return set(HEADING.findall(PAPER.read_text(encoding="utf-8")))


def test_text_files_are_found() -> None:
    rels = {p.relative_to(REPO).as_posix() for p in _text_files()}
    assert "README.md" in rels and "lhgs/__init__.py" in rels


def test_no_file_cites_documents_outside_the_repository() -> None:
    hits = [f"{path.relative_to(REPO)}:{no}: {name}: {line.strip()}"
            for path in _text_files() for no, line in enumerate(_lines(path), 1)
            for name in FORBIDDEN if name in line]
    assert not hits, "cite docs/paper.md or docs/capture_format.md instead:\n" + "\n".join(hits)


def test_paper_has_numbered_sections() -> None:
    sections = _paper_sections()
    assert {str(n) for n in range(10)} <= sections, sorted(sections)


def test_every_paper_citation_names_an_existing_section() -> None:
    sections = _paper_sections()
    bad = []
    for path in _text_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for match in CITATION.finditer(text):
            missing = [s for s in match.groups() if s is not None and s not in sections]
            if missing:
                no = text.count("\n", 0, match.start()) + 1
                bad.append(f"{path.relative_to(REPO)}:{no}: {match.group(0)!r}: no section {', '.join(missing)}")
    assert not bad, f"docs/paper.md has sections {sorted(sections, key=_key)}:\n" + "\n".join(bad)


def test_cited_docs_exist() -> None:
    bad = [f"{path.relative_to(REPO)}:{no}: {name}"
           for path in _text_files() for no, line in enumerate(_lines(path), 1)
           for name in re.findall(r"\bdocs/[\w./-]+?\.md\b", line) if not (REPO / name).is_file()]
    assert not bad, "\n".join(bad)


def _key(section: str) -> tuple[int, ...]:
    return tuple(int(part) for part in section.split("."))
