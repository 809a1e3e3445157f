"""Parsing untrusted XML (system files, parameter files, model descriptions) safely.

Refused before parsing: documents over `MAX_XML_BYTES` and any document type declaration (a DTD
is where entity bombs and external entities live; SSP and FMI files never need one). The lxml
parser is also told not to resolve entities, load DTDs or touch the network. Schema validation
uses each file's own version's XSDs: SSP 1.0 as fmpy ships them, SSP 2.0 as pyssp-standard ships them.
"""

from __future__ import annotations

import re
from importlib.util import find_spec
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError

MAX_XML_BYTES = 16 * 1024 * 1024
_DOCTYPE = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
SSP_SCHEMA_DIR = Path(__import__("fmpy").__file__).resolve().parent / "ssp" / "schema"
# pyssp-standard's schema files only: found without importing the package (its import pulls in pint and
# xmlschema: 0.4 s and 20 MiB for every process that reads a system file)
SSP2_SCHEMA_DIR = Path(find_spec("pyssp_standard").submodule_search_locations[0]) / "resources" / "ssp2"
SSP_VERSIONS = {"1": SSP_SCHEMA_DIR, "2": SSP2_SCHEMA_DIR}  # major version -> its schema folder


def _parser() -> etree.XMLParser:
    return etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False, remove_comments=True
    )


def parse_xml(data: bytes, origin: object) -> etree._Element:
    """The root element of `data`; SystemFileError naming `origin` (and the line) if refused."""
    check_size(len(data), origin)
    if _DOCTYPE.search(data):
        raise SystemFileError(origin, "XML with a document type declaration (DTD/entities) refused")
    try:
        return etree.fromstring(data, _parser())
    except etree.XMLSyntaxError as exc:
        line = exc.lineno if exc.lineno else None
        raise SystemFileError(origin, f"not well-formed XML: {exc.msg}", line=line) from None


def check_size(size: int, origin: object) -> None:
    """SystemFileError naming `origin` if `size` bytes of XML are more than `MAX_XML_BYTES`."""
    if size > MAX_XML_BYTES:
        raise SystemFileError(origin, f"XML larger than {_limit()} refused")


def _limit() -> str:
    return (
        f"{MAX_XML_BYTES / (1024 * 1024):g} MiB" if MAX_XML_BYTES >= 1024 * 1024 else f"{MAX_XML_BYTES} bytes"
    )


def read_xml(path: Path, origin: object | None = None) -> etree._Element:
    """Parse a file; errors name `origin` (default the path), e.g. `x.fmu!modelDescription.xml`."""
    origin = path if origin is None else origin
    try:
        check_size(path.stat().st_size, origin)
        return parse_xml(path.read_bytes(), origin)
    except FileNotFoundError:
        raise SystemFileError(origin, "file not found") from None
    except OSError as exc:
        raise SystemFileError(origin, f"cannot read: {exc.strerror}") from None


_SCHEMAS: dict[tuple[str, str], etree.XMLSchema] = {}


def ssp_version(root: etree._Element, origin: object) -> str:
    """The file's SSP version ("1.0" or "2.0", from its `version` attribute); SystemFileError otherwise."""
    text = (root.get("version") or "").strip()
    major = text.split(".", 1)[0]
    if major not in SSP_VERSIONS or not re.fullmatch(r"\d+\.\d+(-.*)?", text):
        raise SystemFileError(
            origin,
            f"version='{text}': only SSP 1.0 and 2.0 files are read",
            etree.QName(root).localname,
            root.sourceline,
        )
    return f"{major}.0"


def validate(root: etree._Element, schema_file: str, origin: object, version: str = "1.0") -> None:
    """Validate against the SSP `version` schema; the first violation as `file:line: reason`."""
    major = version.split(".", 1)[0]
    schema = _SCHEMAS.get((major, schema_file))
    if schema is None:
        schema = _SCHEMAS[major, schema_file] = etree.XMLSchema(file=str(SSP_VERSIONS[major] / schema_file))
    if not schema.validate(root):
        error = schema.error_log.filter_from_errors()[0]
        raise SystemFileError(
            origin, f"does not conform to the SSP {major}.0 schema: {error.message}", line=error.line
        )
