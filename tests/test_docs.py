"""The text is self-contained: what the code, the README, the report and models/ cite lives in docs/.

- no file outside docs/ cites the paper analysis that is not in the repository (its file name, or a
  finding by number): the findings are in docs/paper-findings.md, cited by name;
- every `docs/<name>.md#<anchor>` cited anywhere outside docs/ names a doc that exists and a heading in
  it (GitHub's anchor of the heading); the links inside docs/ resolve the same way.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT

DOCS = ROOT / "docs"
# built from pieces so that this file does not match itself
UNTRACKED_ANALYSIS = re.compile(r"\b" + "NO" + r"TES\b")
FINDING_BY_NUMBER = re.compile(r"\b" + "find" + r"ings?\s+\d", re.IGNORECASE)
CITATION = re.compile(r"\bdocs/([\w.-]+\.md)(?:#([\w-]+))?")
LINK = re.compile(r"\]\(([^)\s]*)\)")


def project_files() -> list[Path]:
    """Tracked and new (not ignored) text files of the checkout, outside docs/."""
    try:
        listing = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                                 cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the project's file list is unknown")
    files = []
    for name in filter(None, listing.split("\0")):
        path = ROOT / name
        if name.startswith("docs/") or not path.is_file():
            continue
        files.append(path)
    return files


def read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return None  # binary


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(doc: Path) -> set[str]:
    """The anchors of every heading of `doc` (a repeated heading gets -1, -2, ... as on GitHub)."""
    seen: dict[str, int] = {}
    out = set()
    in_code = False
    for line in doc.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if match:
            base = slug(match[1])
            count = seen.get(base, 0)
            seen[base] = count + 1
            out.add(base if count == 0 else f"{base}-{count}")
    return out


def test_slug_is_githubs():
    assert slug("Observer-based default") == "observer-based-default"
    assert slug("The printed law oscillates") == "the-printed-law-oscillates"
    assert slug("`src/clutch_fmu/`: the clutch") == "srcclutch_fmu-the-clutch"
    assert slug("PID gain units") == "pid-gain-units"


def test_nothing_cites_the_analysis_outside_the_repository():
    offenders = []
    for path in project_files():
        text = read_text(path)
        if text is None:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if UNTRACKED_ANALYSIS.search(line) or FINDING_BY_NUMBER.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not offenders, "cite docs/paper-findings.md by name instead:\n" + "\n".join(offenders)


def test_every_cited_doc_and_anchor_exists():
    cited, missing = 0, []
    headings: dict[str, set[str]] = {}
    for path in project_files():
        text = read_text(path)
        if text is None:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for match in CITATION.finditer(line):
                cited += 1
                doc, anchor = DOCS / match[1], match[2]
                where = f"{path.relative_to(ROOT)}:{number}: {match[0]}"
                if not doc.is_file():
                    missing.append(f"{where}: no such file")
                    continue
                if anchor is None:
                    continue
                if doc.name not in headings:
                    headings[doc.name] = anchors(doc)
                if anchor not in headings[doc.name]:
                    missing.append(f"{where}: no heading with that anchor in {doc.name}")
    assert cited > 50  # the code, models/ and the report cite the docs by name (measured: about 80)
    assert not missing, "\n".join(missing)


def test_links_inside_docs_resolve():
    checked, broken = 0, []
    for doc in sorted(DOCS.glob("*.md")):
        for number, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            for target in LINK.findall(line):
                if "://" in target:
                    continue
                file, _, anchor = target.partition("#")
                path = doc if not file else (doc.parent / file)
                checked += 1
                if not path.is_file():
                    broken.append(f"{doc.name}:{number}: {target}: no such file")
                elif anchor and path.suffix == ".md" and anchor not in anchors(path):
                    broken.append(f"{doc.name}:{number}: {target}: no such heading")
    assert checked > 0
    assert not broken, "\n".join(broken)
