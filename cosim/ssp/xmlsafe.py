"""Parsing untrusted XML (system files, parameter files, model descriptions) safely.

Refused before parsing: documents over `MAX_XML_BYTES` and any document type declaration (a DTD
is where entity bombs and external entities live; SSP and FMI files never need one). The lxml
parser is also told not to resolve entities, load DTDs or touch the network. Schema validation
uses the SSP XSDs that fmpy ships.
"""

from __future__ import annotations

import re
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError

MAX_XML_BYTES = 16 * 1024 * 1024
_DOCTYPE = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
SSP_SCHEMA_DIR = Path(__import__("fmpy").__file__).resolve().parent / "ssp" / "schema"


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


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def validate(root: etree._Element, schema_file: str, origin: object) -> None:
    """Validate against an SSP schema; the first violation as `file:line: reason`."""
    schema = _SCHEMAS.get(schema_file)
    if schema is None:
        schema = _SCHEMAS[schema_file] = etree.XMLSchema(file=str(SSP_SCHEMA_DIR / schema_file))
    if not schema.validate(root):
        error = schema.error_log.filter_from_errors()[0]
        raise SystemFileError(
            origin, f"does not conform to the SSP 1.0 schema: {error.message}", line=error.line
        )
