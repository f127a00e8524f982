"""The documentation lives in the repository: no file points outside it, links resolve."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

# Spelled in pieces so that this file does not match itself.
OUTSIDE = ("../" + "shared", "shared" + "/design", "/work" + "/shared", "MODEL" + ".md")
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".ini", ""}


def tracked_files() -> list[Path]:
    """The repository's tracked files (git), or every file outside hidden dirs and results/."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        files = [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*") if p.is_file()
                 and not any(part.startswith(".") or part == "results"
                             for part in p.relative_to(ROOT).parts)]
    return [p for p in files if p.suffix in TEXT_SUFFIXES and p.is_file()]


def test_no_file_refers_outside_the_repository():
    files = tracked_files()
    assert any(p.name == "README.md" for p in files) and len(files) > 20
    hits = []
    for p in files:
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            hits += [f"{p.relative_to(ROOT)}:{n}: {needle}" for needle in OUTSIDE
                     if needle in line]
    assert not hits, "\n".join(hits)


def _sections(md: Path) -> set[int]:
    return {int(m) for m in re.findall(r"^## (\d+)\.", md.read_text(), flags=re.M)}


def test_section_references_to_the_model_exist():
    """Every ``docs/model.md section N`` (or ``sections N-M``) names a real section."""
    have = _sections(DOCS / "model.md")
    assert have == set(range(1, max(have) + 1))
    refs = []
    for p in tracked_files():
        for m in re.finditer(r"docs/model\.md sections? (\d+)(?:-(\d+))?", p.read_text()):
            refs += [(p, int(m.group(1))), (p, int(m.group(2) or m.group(1)))]
    assert refs, "the code points to docs/model.md sections"
    missing = [f"{p.relative_to(ROOT)}: section {n}" for p, n in refs if n not in have]
    assert not missing, missing


MARKDOWN = sorted([ROOT / "README.md", *DOCS.glob("*.md")])


@pytest.mark.parametrize("md", MARKDOWN, ids=[p.name for p in MARKDOWN])
def test_relative_links_resolve(md):
    """Markdown links and images to files in the repository point at existing files."""
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text())
    local = [t for t in targets if "://" not in t and not t.startswith("mailto:")]
    missing = [t for t in local if not (md.parent / t).exists()]
    assert not missing, missing
