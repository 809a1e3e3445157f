"""The fixture of the conformance corpus (tests/conftest.py imports it): `conformance_corpus`, the corpus
FMUs of tests/conformance_corpus/cases.py, each built when a test first asks for it, once per session."""

from __future__ import annotations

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


@pytest.fixture(scope="session")
def conformance_corpus(tmp_path_factory) -> Corpus:
    return Corpus(tmp_path_factory.mktemp("conformance_corpus"))
