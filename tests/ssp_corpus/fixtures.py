"""Fixtures of the SSP corpus (tests/conftest.py imports them): `blocks`, the purpose-built block FMUs
(tests/cfmu_blocks) built once per session, and `corpus`, which lays a corpus case out the way its
tool ships it: the case's files copied into a fresh folder with the FMUs its system files name under
`resources/` (`resources/0001_Gain.fmu` is the Gain block: OMSimulator numbers its resources), or
zipped into an `.ssp` archive."""

from __future__ import annotations

import re
import shutil
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "cfmu_blocks"))
from blocks_spec import BLOCKS  # noqa: E402

# a component source naming a block: [resources/][NNNN_]<Block>.fmu
SOURCE = re.compile(r'source="((?:resources/)?(?:\d+_)?(\w+)\.fmu)"')


@pytest.fixture(scope="session")
def blocks(tmp_path_factory) -> dict[str, Path]:
    """Block name -> its FMU, each built once."""
    out = tmp_path_factory.mktemp("cfmu_blocks")
    return {name: spec.build(out) for name, spec in BLOCKS.items()}


def lay_out(case: str, target: Path, blocks: dict[str, Path]) -> Path:
    """Copy corpus case `case` into `target` with the FMUs its system files name; the folder."""
    source = HERE / case
    if not source.is_dir():
        raise FileNotFoundError(f"{source}: no such corpus case")
    shutil.copytree(source, target)
    for ssd in target.rglob("*.ssd"):
        for relative, block in SOURCE.findall(ssd.read_text()):
            fmu = ssd.parent / relative
            fmu.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(blocks[block], fmu)
    return target


@pytest.fixture
def corpus(tmp_path, blocks) -> Callable[..., Path]:
    """corpus(case) -> the case's SystemStructure.ssd in a folder with its FMUs;
    corpus(case, archive=True) -> the same zipped as <case>.ssp."""

    def make(case: str, archive: bool = False) -> Path:
        folder = lay_out(case, tmp_path / case, blocks)
        if not archive:
            return folder / "SystemStructure.ssd"
        ssp = tmp_path / f"{case}.ssp"
        with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(folder.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(folder).as_posix())
        return ssp

    return make
