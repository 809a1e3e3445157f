"""`cosim pack SYSTEM.ssd OUT.ssp`: a self-contained SSP archive of a system file and what it references.

The archive holds the `.ssd` as `SystemStructure.ssd`, every FMU its components name as
`resources/NAME.fmu`, every `.ssv` (ParameterBinding `source`) and `.ssm` (ParameterMapping `source`)
under `resources/`, with the `source` attributes rewritten to those names; nothing else. A component
that is itself a system file goes in as an archive of its own: a nested `.ssp` as it is, a nested
`.ssd` packed the same way (recursively) into `resources/NAME.ssp`. OUT is written to a
temporary file beside it and renamed into place (an existing OUT is replaced whole, never half-written).
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError
from .ssd import NS, SSD_TYPE, SSP_TYPE, read_ssd
from .xmlsafe import read_xml

SSD_NAME = "SystemStructure.ssd"


def _member(names: dict[Path, str], path: Path, suffix: str) -> str:
    """The archive name `resources/STEM.suffix` of a referenced file (the same file: the same name;
    another file of the same name: STEM_2, STEM_3, ...)."""
    if path not in names:
        taken = set(names.values())
        stem, n = path.stem, 1
        name = f"resources/{stem}{suffix}"
        while name in taken:
            n += 1
            name = f"resources/{stem}_{n}{suffix}"
        names[path] = name
    return names[path]


def pack(system: str | Path, out: str | Path) -> list[str]:
    """Write the archive `out` of the system file `system` (module docstring); its member names."""
    system, out = Path(system), Path(out)
    if system.suffix.lower() != ".ssd":
        raise SystemFileError(system, "cosim pack takes a system file (.ssd); an .ssp is packed already")
    read_ssd(system).close()  # the whole system checked (schema, references, no self-inclusion) first
    root = read_xml(system)
    base = system.resolve().parent
    files: dict[Path, str] = {}

    def referenced(element: etree._Element, what: str) -> Path:
        source = element.get("source")
        path = (base / source.removeprefix("file:")).resolve()
        if not path.is_file():
            raise SystemFileError(system, f"{what} '{source}': no such file", etree.QName(element).localname,
                                  element.sourceline)
        return path

    def rewrite(element: etree._Element, suffix: str, what: str) -> None:
        element.set("source", _member(files, referenced(element, what), suffix))

    with tempfile.TemporaryDirectory(prefix="cosim_pack_") as scratch:
        for c in root.iterfind(".//ssd:Component", NS):
            suffix = Path(c.get("source", "")).suffix.lower()
            what = f"component '{c.get('name')}'"
            if c.get("type") == SSP_TYPE or suffix == ".ssp":
                rewrite(c, ".ssp", f"{what}: system archive")
            elif c.get("type") == SSD_TYPE or suffix == ".ssd":
                nested = referenced(c, f"{what}: system file")
                inner = Path(scratch) / f"{len(files)}" / f"{nested.stem}.ssp"
                inner.parent.mkdir()
                pack(nested, inner)
                c.set("source", _member(files, inner, ".ssp"))
                if c.get("type") is not None:
                    c.set("type", SSP_TYPE)
            else:
                rewrite(c, ".fmu", f"{what}: FMU")
        for b in root.iterfind(".//ssd:ParameterBinding[@source]", NS):
            rewrite(b, ".ssv", "parameter file")
        for m in root.iterfind(".//ssd:ParameterMapping[@source]", NS):
            rewrite(m, ".ssm", "parameter mapping file")
        text = etree.tostring(root.getroottree(), xml_declaration=True, encoding="UTF-8")
        out.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
        os.close(handle)
        try:
            with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
                archive.writestr(SSD_NAME, text)
                for path, name in files.items():
                    archive.write(path, name)
            os.replace(temporary, out)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise
    return [SSD_NAME, *files.values()]
