"""An FMU's modelDescription.xml, read safely: the one reader of the master, the checker and the hosts.

The file is untrusted. It is read from the archive after the archive's member checks
(`cosim.ssp.archive.check_members`), or from a folder the FMU was extracted into, and refused, like
every XML file here, if it is larger than `cosim.ssp.xmlsafe.MAX_XML_BYTES` or declares a document
type, in whatever encoding it is (`cosim.ssp.xmlsafe.parse_xml`). Then:

- `description_bytes(fmu)`: the file as stored (its encoding: `cosim.ssp.xmlsafe.document_encoding`);
- `description_root(fmu)`: the parsed lxml root, with line numbers (the static conformance rules, the
  generationTool a waiver matches);
- `model_description(fmu)`: fmpy's `ModelDescription` (`fmpy.read_model_description`, not validated
  against the schema: that is a conformance rule of its own), what the hosts drive an FMU by.

Every refusal is a `DescriptionError` (a `SystemFileError`): `FMU!modelDescription.xml: reason` when
the XML is unsafe or missing, `FMU: modelDescription.xml: fmpy's reason` when fmpy cannot read it.
"""

from __future__ import annotations

from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import ModelDescription
from lxml import etree

from ..errors import SystemFileError
from ..ssp import xmlsafe
from ..ssp.archive import read_member

NAME = "modelDescription.xml"
BINARY_FOLDER = "binaries/linux64"


class DescriptionError(SystemFileError):
    """modelDescription.xml cannot be used; `cause` is why, without the file's name."""

    def __init__(self, where: object, reason: str, cause: str | None = None, line: int | None = None):
        super().__init__(where, reason, line=line)
        self.cause = reason if cause is None else cause


def binary_member(identifier: str) -> str:
    """The archive member of the linux64 binary of a modelIdentifier."""
    return f"{BINARY_FOLDER}/{identifier}.so"


def _origin(fmu: Path, origin: object | None) -> str:
    return f"{fmu if origin is None else origin}!{NAME}"


def _member(fmu: Path, where: str) -> bytes:
    """modelDescription.xml from the archive, after the member checks and within the size bound."""
    return read_member(fmu, NAME, lambda size: xmlsafe.check_size(size, where))


def description_bytes(fmu: Path, origin: object | None = None) -> bytes:
    """modelDescription.xml of `fmu` (an archive or the folder it was extracted into) as it is stored, after
    the archive's member checks and within the size bound (not parsed: `cosim.ssp.xmlsafe.document_encoding`
    tells its encoding); errors name `origin` (default `fmu`)."""
    fmu = Path(fmu)
    where = _origin(fmu, origin)
    try:
        if fmu.is_dir():
            return xmlsafe.read_bytes(fmu / NAME, where)
        return _member(fmu, where)
    except SystemFileError as exc:
        raise DescriptionError(exc.path, exc.reason, line=exc.line) from None


def description_root(fmu: Path, origin: object | None = None) -> etree._Element:
    """The root element of modelDescription.xml of `fmu` (an archive or the folder it was extracted
    into), parsed safely (any encoding; a DTD refused); errors name `origin` (default `fmu`)."""
    fmu = Path(fmu)
    data = description_bytes(fmu, origin)
    try:
        return xmlsafe.parse_xml(data, _origin(fmu, origin))
    except SystemFileError as exc:
        raise DescriptionError(exc.path, exc.reason, line=exc.line) from None


def model_description(fmu: Path, origin: object | None = None) -> ModelDescription:
    """fmpy's reading of modelDescription.xml of `fmu` (an archive or the folder it was extracted
    into), after the safe XML checks; errors name `origin` (default `fmu`)."""
    fmu = Path(fmu)
    description_root(fmu, origin)  # size and DTD checks before fmpy parses
    try:
        return read_model_description(str(fmu), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions with its own messages
        raise DescriptionError(fmu if origin is None else origin, f"{NAME}: {exc}", cause=str(exc)) from None
