"""The safe XML reader in every encoding XML 1.0 lets a document be in: a DTD or an entity is refused
whatever the encoding (UTF-8/16/32, with or without a byte order mark), the same document without one
reads to the same tree, and a document that cannot be decoded, or whose declaration contradicts its
bytes, is refused with one line. Through the reader itself, `description_root` of a zipped FMU and the
SSD reader."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest
from lxml import etree
from ssp_files import binding, parameters, ssd

from cosim.errors import SystemFileError
from cosim.fmi.description import DescriptionError, description_bytes, description_root, model_description
from cosim.ssp import xmlsafe
from cosim.ssp.ssd import read_ssd
from cosim.ssp.xmlsafe import declared_encoding, document_encoding, parse_xml

DTD_REFUSED = "XML with a document type declaration (DTD/entities) refused"
BOMS = {"utf-8": b"\xef\xbb\xbf", "utf-16-le": b"\xff\xfe", "utf-16-be": b"\xfe\xff",
        "utf-32-le": b"\xff\xfe\x00\x00", "utf-32-be": b"\x00\x00\xfe\xff"}

# (case, Python codec, the name in the declaration or None for none, with the byte order mark)
ENCODINGS = [
    ("utf-8", "utf-8", "UTF-8", False),
    ("utf-8, no declaration", "utf-8", None, False),
    ("utf-8 with BOM", "utf-8", "UTF-8", True),
    ("utf-8 with BOM, no declaration", "utf-8", None, True),
    ("utf-16-le with BOM", "utf-16-le", "UTF-16", True),
    ("utf-16-be with BOM", "utf-16-be", "UTF-16", True),
    ("utf-16-le with BOM, no declaration", "utf-16-le", None, True),
    ("utf-16-le without BOM", "utf-16-le", "UTF-16", False),
    ("utf-16-be without BOM", "utf-16-be", "UTF-16", False),
    ("utf-16-le without BOM, declared UTF-16LE", "utf-16-le", "UTF-16LE", False),
    ("utf-32-le with BOM", "utf-32-le", "UTF-32", True),
    ("utf-32-be with BOM", "utf-32-be", "UTF-32", True),
    ("utf-32-le without BOM", "utf-32-le", "UTF-32", False),
    ("utf-32-be without BOM", "utf-32-be", "UTF-32", False),
    ("iso-8859-15", "iso8859-15", "ISO-8859-15", False),
]
IDS = [case[0] for case in ENCODINGS]

DTDS = {
    "internal entity": ('<!DOCTYPE a [<!ENTITY e "expanded">]>\n', "&e;"),
    "external entity": ('<!DOCTYPE a [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n', "&e;"),
    "parameter entity": ('<!DOCTYPE a [<!ENTITY % p SYSTEM "file:///etc/passwd"> %p;]>\n', ""),
    "external DTD": ('<!DOCTYPE a SYSTEM "http://example.invalid/a.dtd">\n', ""),
    "bare ENTITY": ('<!ENTITY e "expanded">\n', ""),
}


def encode(text: str, codec: str, declared: str | None, bom: bool) -> bytes:
    """`text` (which starts with an XML declaration naming UTF-8) in `codec`, its declaration naming
    `declared` (dropped if None), with or without the byte order mark."""
    text = re.sub(r'encoding="[^"]*"', f'encoding="{declared}"', text, count=1) if declared else \
        re.sub(r"^<\?xml[^>]*\?>\n?", "", text, count=1)
    return (BOMS[codec] if bom else b"") + text.encode(codec)


def document(dtd: str = "", use: str = "") -> str:
    """A small document with a non-ASCII attribute, a DTD (`dtd`) and an entity reference (`use`)."""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n{dtd}<a name="Kupplung \u00fc\u00df \u20ac">\n'
            f'  <b value="1.5">text {use}</b>\n  <c/>\n</a>\n')


def canonical(root: etree._Element) -> str:
    return etree.tostring(root, method="c14n").decode()


def one_line_refusal(data: bytes, origin: str = "doc.xml") -> str:
    with pytest.raises(SystemFileError) as info:
        parse_xml(data, origin)
    message = str(info.value)
    assert "\n" not in message and message.startswith(origin)
    return message


@pytest.mark.parametrize(("case", "codec", "declared", "bom"), ENCODINGS, ids=IDS)
def test_the_same_document_reads_to_the_same_tree_in_every_encoding(case, codec, declared, bom):
    expected = canonical(parse_xml(document().encode("utf-8"), "reference"))
    data = encode(document(), codec, declared, bom)
    assert canonical(parse_xml(data, case)) == expected
    assert parse_xml(data, case).get("name") == "Kupplung \u00fc\u00df \u20ac"
    assert parse_xml(data, case)[0].sourceline == (3 if declared else 2)  # line numbers as in the file
    assert document_encoding(data) == codec
    assert declared_encoding(data) == declared


@pytest.mark.parametrize("dtd", list(DTDS), ids=list(DTDS))
@pytest.mark.parametrize(("case", "codec", "declared", "bom"), ENCODINGS, ids=IDS)
def test_a_dtd_is_refused_in_every_encoding(case, codec, declared, bom, dtd):
    data = encode(document(*DTDS[dtd]), codec, declared, bom)
    assert one_line_refusal(data) == f"doc.xml: {DTD_REFUSED}"


def test_a_dtd_spelled_in_utf7_is_refused():
    """libxml2 reads UTF-7 (through iconv), where '<' can be '+ADw-': no DTD reaches it unlooked-at."""
    data = document(*DTDS["external entity"]).replace("UTF-8", "UTF-7").encode("utf-7")
    data = data.replace(b"<!", b"+ADw-!")
    assert b"<!DOCTYPE" not in data and document_encoding(data) == "utf-7"
    assert one_line_refusal(data) == f"doc.xml: {DTD_REFUSED}"


BAD = [
    ("declared UTF-16, bytes UTF-8", document().replace("UTF-8", "UTF-16").encode("utf-8"),
     "doc.xml: declares encoding 'UTF-16' but its bytes are in an ASCII-compatible encoding"),
    ("declared UTF-32, bytes UTF-8", document().replace("UTF-8", "UTF-32").encode("utf-8"),
     "doc.xml: declares encoding 'UTF-32' but its bytes are in an ASCII-compatible encoding"),
    ("declared UTF-8, bytes UTF-16 with BOM", BOMS["utf-16-le"] + document().encode("utf-16-le"),
     "doc.xml: declares encoding 'UTF-8' but its bytes are UTF-16-LE"),
    ("declared UTF-8, bytes UTF-16 BE without BOM", document().encode("utf-16-be"),
     "doc.xml: declares encoding 'UTF-8' but its bytes are UTF-16-BE"),
    ("declared UTF-16BE, bytes UTF-16 LE", BOMS["utf-16-le"] + document().replace("UTF-8", "UTF-16BE")
     .encode("utf-16-le"), "doc.xml: declares encoding 'UTF-16BE' but its bytes are UTF-16-LE"),
    ("declared UTF-16, bytes UTF-32", BOMS["utf-32-le"] + document().replace("UTF-8", "UTF-16")
     .encode("utf-32-le"), "doc.xml: declares encoding 'UTF-16' but its bytes are UTF-32-LE"),
    ("declared ISO-8859-1 after a UTF-8 BOM", BOMS["utf-8"] + document().replace("UTF-8", "ISO-8859-1")
     .encode("utf-8"), "doc.xml: declares encoding 'ISO-8859-1' but starts with a UTF-8 byte order mark"),
    ("an unknown encoding", document().replace("UTF-8", "X-NO-SUCH").encode("utf-8"),
     "doc.xml: declares encoding 'X-NO-SUCH', which is not known"),
    ("UTF-16 without BOM or declaration", '<?xml version="1.0"?>\n<a/>'.encode("utf-16-le"),
     "doc.xml: looks like UTF-16-LE but has neither a byte order mark nor an encoding declaration"),
    ("UTF-32 without BOM or declaration", "<a/>".encode("utf-32-be"),
     "doc.xml: looks like UTF-32-BE but has neither a byte order mark nor an encoding declaration"),
    ("UTF-16 without BOM, no '<?'", "<a/>".encode("utf-16-le"),
     "doc.xml:1: a NUL character (U+0000) read as UTF-8: in another encoding, without a byte order mark "
     "or declaration?"),
    ("invalid UTF-8", b'<?xml version="1.0" encoding="UTF-8"?>\n<a>\n\xc3(</a>',
     "doc.xml:3: not valid UTF-8: bytes c3 (invalid continuation byte)"),
    ("Latin-1 bytes, no declaration", b'<a>\n<b name="Kupplung \xfc"/></a>',
     "doc.xml:2: not valid UTF-8: bytes fc (invalid start byte)"),
    ("UTF-16 cut in a code unit", (BOMS["utf-16-le"] + document().replace("UTF-8", "UTF-16")
                                   .encode("utf-16-le"))[:-1],
     "doc.xml:5: not valid UTF-16-LE: bytes 0a (truncated data)"),
    ("UCS-4 2143", b"\x00\x00\xff\xfe" + "<a/>".encode("utf-32-le"),
     "doc.xml: UCS-4 in an unusual octet order (2143 or 3412) is not read"),
    ("EBCDIC", '<?xml version="1.0" encoding="cp500"?><a/>'.encode("cp500"),
     "doc.xml: an EBCDIC encoding is not read"),
]


@pytest.mark.parametrize(("data", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_a_document_that_cannot_be_decoded_is_refused_with_one_line(data, message):
    assert one_line_refusal(data) == message


def test_document_encoding_refuses_what_parse_xml_refuses():
    for _, data, message in BAD:
        if "declares" in message or "neither" in message or "not read" in message:
            with pytest.raises(ValueError, match=re.escape(message.split(": ", 1)[1])):
                document_encoding(data)


def test_the_parser_resolves_no_entity_itself():
    """The second line of defence, were the DTD check bypassed: lxml expands nothing, loads nothing."""
    data = document(*DTDS["internal entity"]).encode("utf-8")
    root = etree.fromstring(data, xmlsafe._parser())
    assert "expanded" not in etree.tostring(root).decode()
    external = etree.fromstring(document(*DTDS["external entity"]).encode("utf-8"), xmlsafe._parser())
    assert "root:" not in etree.tostring(external).decode()


# -- through description_root of a zipped FMU -----------------------------------------------------------
def recoded(fmu: Path, out: Path, codec: str, declared: str | None, bom: bool, dtd: str = "") -> Path:
    """A copy of `fmu` whose modelDescription.xml is in `codec` (and declares `dtd` if given)."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                if dtd:
                    text = text.replace("<fmiModelDescription", dtd + "<fmiModelDescription", 1)
                data = encode(text, codec, declared, bom)
            target.writestr(info, data)
    return out


@pytest.mark.parametrize(("case", "codec", "declared", "bom"), ENCODINGS, ids=IDS)
def test_description_root_of_a_zipped_fmu_in_every_encoding(actuator_fmu, tmp_path, case, codec, declared,
                                                            bom):
    expected = canonical(description_root(actuator_fmu))
    plain = recoded(actuator_fmu, tmp_path / "Plain.fmu", codec, declared, bom)
    assert canonical(description_root(plain)) == expected
    assert document_encoding(description_bytes(plain)) == codec
    assert document_encoding(description_bytes(actuator_fmu)) == "utf-8"
    for name, (dtd, _) in DTDS.items():
        evil = recoded(actuator_fmu, tmp_path / "Evil.fmu", codec, declared, bom, dtd)
        for read in (description_root, model_description):
            with pytest.raises(DescriptionError) as info:
                read(evil)
            assert str(info.value) == f"{evil}!modelDescription.xml: {DTD_REFUSED}", name


def test_a_description_declaring_utf16_in_utf8_bytes_is_refused(actuator_fmu, tmp_path):
    liar = recoded(actuator_fmu, tmp_path / "Liar.fmu", "utf-8", "UTF-16", False)
    with pytest.raises(DescriptionError) as info:
        description_root(liar)
    assert str(info.value) == (f"{liar}!modelDescription.xml: declares encoding 'UTF-16' but its bytes are "
                               "in an ASCII-compatible encoding")


def test_fmpy_reads_a_utf16_description_as_the_utf8_one(actuator_fmu, tmp_path):
    """What the hosts drive the FMU by, after the safe reader let the file through."""
    utf16 = recoded(actuator_fmu, tmp_path / "Utf16.fmu", "utf-16-le", "UTF-16", True)
    a, b = model_description(actuator_fmu), model_description(utf16)
    assert a.guid == b.guid and [v.name for v in a.modelVariables] == [v.name for v in b.modelVariables]


# -- through the SSD reader -------------------------------------------------------------------------------
def system_text(dtd: str = "") -> str:
    body = ('<ssd:Connectors><ssd:Connector name="u\u00fc" kind="input"><ssc:Real/></ssd:Connector>'
            '</ssd:Connectors>'
            + binding(values=parameters({"p\u00e9": ("Real", "2.5"), "s": ("String", "Kupplung \u20ac")})))
    text = ssd(body)
    return text.replace("<ssd:SystemStructureDescription", dtd + "<ssd:SystemStructureDescription", 1)


@pytest.mark.parametrize(("case", "codec", "declared", "bom"), ENCODINGS, ids=IDS)
def test_the_ssd_reader_in_every_encoding(tmp_path, case, codec, declared, bom):
    reference = tmp_path / "reference.ssd"
    reference.write_bytes(encode(system_text(), "utf-8", declared and "UTF-8", False))  # the same lines
    expected = read_ssd(reference)
    path = tmp_path / "system.ssd"
    path.write_bytes(encode(system_text(), codec, declared, bom))
    structure = read_ssd(path)
    assert structure.root.connectors == expected.root.connectors and "u\u00fc" in structure.root.connectors
    assert [(p.name, p.value) for p in structure.root.parameters] == \
        [(p.name, p.value) for p in expected.root.parameters] == [("p\u00e9", 2.5), ("s", "Kupplung \u20ac")]
    assert structure.warnings == []  # SSP asks for no encoding in particular
    for name, (dtd, _) in DTDS.items():
        path.write_bytes(encode(system_text(dtd), codec, declared, bom))
        with pytest.raises(SystemFileError) as info:
            read_ssd(path)
        assert str(info.value) == f"{path}: {DTD_REFUSED}", name
