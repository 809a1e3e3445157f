"""The fixture of the conformance corpus (tests/conftest.py imports it): `conformance_corpus`, the corpus
FMUs of tests/conformance_corpus/cases.py, each built when a test first asks for it, once per session."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conformance_corpus.builder import build_case
from conformance_corpus.cases import CASES


class Corpus:
    """Case name -> its FMU (built on first access into `folder`)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.built: dict[str, Path] = {}

    def __getitem__(self, name: str) -> Path:
        if name not in self.built:
            self.built[name] = build_case(CASES[name], self.folder)
        return self.built[name]

    def all(self, jobs: int = 2) -> dict[str, Path]:
        """Every case's FMU, the missing ones built `jobs` at a time (gcc runs in a subprocess)."""
        missing = [name for name in CASES if name not in self.built]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            for name, path in zip(missing, pool.map(lambda n: build_case(CASES[n], self.folder), missing),
                                  strict=True):
                self.built[name] = path
        return {name: self.built[name] for name in CASES}


@pytest.fixture(scope="session")
def conformance_corpus(tmp_path_factory) -> Corpus:
    return Corpus(tmp_path_factory.mktemp("conformance_corpus"))
