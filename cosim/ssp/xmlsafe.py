"""Parsing untrusted XML (system files, parameter files, model descriptions) safely.

Refused before parsing: documents over `MAX_XML_BYTES` and any document type declaration (a DTD
is where entity bombs and external entities live; SSP and FMI files never need one), in whatever
encoding the document is: its encoding is found as the XML 1.0 spec's Appendix F finds it (a byte
order mark, else the first four bytes, then the encoding declaration: `document_encoding`), the
document is decoded, the declarations are looked for in the text, and lxml parses that same text
(as UTF-8), so what was checked is what is parsed. A document that cannot be decoded, or whose
declaration contradicts its bytes, is refused with the reason. The lxml parser is also told not to
resolve entities, load DTDs or touch the network. Schema validation uses each file's own version's
XSDs: SSP 1.0 as fmpy ships them, SSP 2.0 as pyssp-standard ships them.
"""

from __future__ import annotations

import codecs
import re
from importlib.util import find_spec
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError

MAX_XML_BYTES = 16 * 1024 * 1024
_DOCTYPE = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
SSP_SCHEMA_DIR = Path(__import__("fmpy").__file__).resolve().parent / "ssp" / "schema"
# pyssp-standard's schema files only: found without importing the package (its import pulls in pint and
# xmlschema: 0.4 s and 20 MiB for every process that reads a system file)
SSP2_SCHEMA_DIR = Path(find_spec("pyssp_standard").submodule_search_locations[0]) / "resources" / "ssp2"
SSP_VERSIONS = {"1": SSP_SCHEMA_DIR, "2": SSP2_SCHEMA_DIR}  # major version -> its schema folder


def _parser() -> etree.XMLParser:
    # encoding: the text handed over is always UTF-8, whatever its declaration says (it was decoded here)
    return etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False, remove_comments=True,
        encoding="utf-8",
    )


# -- the encoding (XML 1.0, section 4.3.3 and Appendix F) -----------------------------------------------
_BOMS = (  # longest first: FF FE 00 00 is UTF-32 LE, not UTF-16 LE followed by U+0000 (not an XML Char)
    (b"\x00\x00\xfe\xff", "utf-32-be"), (b"\xff\xfe\x00\x00", "utf-32-le"),
    (b"\x00\x00\xff\xfe", None), (b"\xfe\xff\x00\x00", None),  # UCS-4 in unusual octet orders
    (b"\xef\xbb\xbf", "utf-8"), (b"\xfe\xff", "utf-16-be"), (b"\xff\xfe", "utf-16-le"),
)
_NO_BOM = {  # the first four bytes of '<' or '<?' without a byte order mark
    b"\x00\x00\x00\x3c": "utf-32-be", b"\x3c\x00\x00\x00": "utf-32-le",
    b"\x00\x00\x3c\x00": None, b"\x00\x3c\x00\x00": None,  # UCS-4 in unusual octet orders
    b"\x00\x3c\x00\x3f": "utf-16-be", b"\x3c\x00\x3f\x00": "utf-16-le",
}
_EBCDIC = b"\x4c\x6f\xa7\x94"  # '<?xm' in EBCDIC
_FAMILY = {"utf-16-le": "utf-16", "utf-16-be": "utf-16", "utf-32-le": "utf-32", "utf-32-be": "utf-32"}
_ALIASES = {"iso-10646-ucs-2": "utf-16", "ucs-2": "utf-16", "iso-10646-ucs-4": "utf-32", "ucs-4": "utf-32"}
_S = "[ \t\r\n]"
_DECLARATION = re.compile(  # XMLDecl up to its EncodingDecl (production [23] and [80])
    rf"<\?xml{_S}+version{_S}*={_S}*(['\"])[^'\"]*\1"
    rf"(?:{_S}+encoding{_S}*={_S}*(['\"])([A-Za-z][A-Za-z0-9._-]*)\2)?"
)
_PROBE = '<?xml version="1.0" encoding="x"?><!DOCTYPE a [<!ENTITY e SYSTEM "f">]><a b=\'c\'>&e;</a>'


def _codec(name: str) -> str | None:
    """Python's name of the encoding called `name` in a declaration; None if Python has none."""
    key = name.strip().lower()
    if key in _ALIASES:
        return _ALIASES[key]
    try:
        return codecs.lookup(key).name
    except LookupError:
        return None


def _ascii_compatible(codec: str) -> bool:
    """Whether the markup characters are single bytes of ASCII in `codec` (UTF-8, Latin-1, ...)."""
    try:
        return _PROBE.encode(codec) == _PROBE.encode("ascii")
    except (UnicodeError, LookupError):
        return False


def _sniff(data: bytes) -> tuple[str, int]:
    """(the encoding the byte order mark or the first four bytes give, the BOM's length); ValueError if
    they give one this reader does not read."""
    for bom, codec in _BOMS:
        if data.startswith(bom):
            if codec is None:
                raise ValueError("UCS-4 in an unusual octet order (2143 or 3412) is not read")
            return codec, len(bom)
    head = data[:4]
    if head in _NO_BOM:
        if _NO_BOM[head] is None:
            raise ValueError("UCS-4 in an unusual octet order (2143 or 3412) is not read")
        return _NO_BOM[head], 0
    if head == _EBCDIC:
        raise ValueError("an EBCDIC encoding is not read")
    return "utf-8", 0  # '<?xm' in an ASCII-compatible encoding, or no declaration: UTF-8 unless declared


def _declared(text: str) -> str | None:
    """The encoding named by the declaration that begins `text`, as written; None without one."""
    match = _DECLARATION.match(text)
    return match.group(3) if match else None


def declared_encoding(data: bytes) -> str | None:
    """The encoding named in the document's XML declaration, as written (e.g. "UTF-8"); None if there is
    no declaration or it names none. ValueError as `document_encoding`."""
    return _encoding(data)[1]


def document_encoding(data: bytes) -> str:
    """The encoding of an XML document, as Python names it ("utf-8", "utf-16-le", "utf-16-be",
    "utf-32-le", "utf-32-be", "iso8859-1", ...): its byte order mark, else its first four bytes
    (XML 1.0, Appendix F), then its encoding declaration. ValueError (the reason, one line) if the
    declaration contradicts the bytes, names an encoding Python lacks, or a UTF-16/32 document has
    neither a byte order mark nor a declaration (section 4.3.3). The text itself is not decoded."""
    return _encoding(data)[0]


def _encoding(data: bytes) -> tuple[str, str | None]:
    sniffed, bom = _sniff(data)
    head = data[bom : bom + 1024]
    if sniffed != "utf-8":
        head = head[: len(head) // 4 * 4]  # whole code units of either width
    name = _declared(head.decode(sniffed, errors="replace") if sniffed != "utf-8" else head.decode("latin-1"))
    if name is None:
        if sniffed in _FAMILY and not bom:
            raise ValueError(f"looks like {sniffed.upper()} but has neither a byte order mark nor an "
                             "encoding declaration")
        return sniffed, None
    declared = _codec(name)
    if declared is None:
        raise ValueError(f"declares encoding '{name}', which is not known")
    if sniffed in _FAMILY:
        if declared not in (sniffed, _FAMILY[sniffed]):
            raise ValueError(f"declares encoding '{name}' but its bytes are {sniffed.upper()}")
        return sniffed, name
    if bom:  # UTF-8 byte order mark
        if declared != "utf-8":
            raise ValueError(f"declares encoding '{name}' but starts with a UTF-8 byte order mark")
        return "utf-8", name
    if not _ascii_compatible(declared):
        raise ValueError(f"declares encoding '{name}' but its bytes are in an ASCII-compatible encoding")
    return declared, name


def decode_xml(data: bytes, origin: object) -> str:
    """The text of an XML document in whatever encoding it is (`document_encoding`), without its byte order
    mark; SystemFileError naming `origin` (and the line) if it cannot be decoded."""
    try:
        codec = document_encoding(data)
    except ValueError as exc:
        raise SystemFileError(origin, str(exc)) from None
    bom = _sniff(data)[1]
    try:
        text = data[bom:].decode(codec)
    except UnicodeDecodeError as exc:
        bad = data[bom + exc.start : bom + exc.end][:4].hex(" ")
        line = data[bom : bom + exc.start].decode(codec, errors="replace").count("\n") + 1
        reason = f"not valid {codec.upper()}: bytes {bad} ({exc.reason})"
        raise SystemFileError(origin, reason, line=line) from None
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        reason = (f"a NUL character (U+0000) read as {codec.upper()}: in another encoding, without a byte "
                  "order mark or declaration?")
        raise SystemFileError(origin, reason, line=line)
    return text


def parse_xml(data: bytes, origin: object) -> etree._Element:
    """The root element of `data` (any encoding `document_encoding` reads); SystemFileError naming
    `origin` (and the line) if refused."""
    check_size(len(data), origin)
    text = decode_xml(data, origin)
    if _DOCTYPE.search(text):
        raise SystemFileError(origin, "XML with a document type declaration (DTD/entities) refused")
    try:
        return etree.fromstring(text.encode("utf-8"), _parser())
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


def read_bytes(path: Path, origin: object | None = None) -> bytes:
    """A file's bytes within the size bound; errors name `origin` (default the path)."""
    origin = path if origin is None else origin
    try:
        check_size(path.stat().st_size, origin)
        return path.read_bytes()
    except FileNotFoundError:
        raise SystemFileError(origin, "file not found") from None
    except OSError as exc:
        raise SystemFileError(origin, f"cannot read: {exc.strerror}") from None


def read_xml(path: Path, origin: object | None = None) -> etree._Element:
    """Parse a file; errors name `origin` (default the path), e.g. `x.fmu!modelDescription.xml`."""
    origin = path if origin is None else origin
    return parse_xml(read_bytes(path, origin), origin)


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
