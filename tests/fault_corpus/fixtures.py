"""The fixture of the fault corpus (tests/conftest.py imports it): `fault_corpus`, every FMU of
tests/fault_corpus/builder.py `FAULTS`, built once per session (two gcc at a time)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from fault_corpus.builder import FAULTS, build_fault, patched_common


@pytest.fixture(scope="session")
def fault_corpus(tmp_path_factory) -> dict[str, Path]:
    """Fault name -> its FMU."""
    folder = tmp_path_factory.mktemp("fault_corpus")
    common = patched_common(folder)
    with ThreadPoolExecutor(max_workers=2) as pool:
        paths = list(pool.map(lambda fault: build_fault(fault, folder, common), FAULTS.values()))
    return dict(zip(FAULTS, paths, strict=True))
