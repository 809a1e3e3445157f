"""Copies of an FMU with its modelDescription.xml edited: for the checker's and the readers' tests."""

from __future__ import annotations

import zipfile
from pathlib import Path


def edited_copy(fmu: Path, out: Path, old: str, new: str) -> Path:
    """A copy of `fmu` whose modelDescription.xml has `old` (exactly once) replaced by `new`."""
    with zipfile.ZipFile(fmu) as source:
        xml = source.read("modelDescription.xml").decode("utf-8")
        assert xml.count(old) == 1, old
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
            for info in source.infolist():
                data = (
                    xml.replace(old, new).encode()
                    if info.filename == "modelDescription.xml"
                    else source.read(info)
                )
                target.writestr(info, data)
    return out


def reencoded_copy(fmu: Path, out: Path, encoding: str, declared: str, prefix: str = "") -> Path:
    """A copy of `fmu` whose modelDescription.xml is declared `declared` and stored in Python's
    `encoding` (a codec, "utf-16" with its byte order mark), `prefix` written after the declaration."""
    with zipfile.ZipFile(fmu) as source:
        xml = source.read("modelDescription.xml").decode("utf-8")
        head, body = xml.split("?>", 1)
        text = f'<?xml version="1.0" encoding="{declared}"?>' + prefix + body
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
            for info in source.infolist():
                data = text.encode(encoding) if info.filename == "modelDescription.xml" else source.read(info)
                target.writestr(info, data)
    return out


def with_default_experiment(fmu: Path, out: Path, attributes: str) -> Path:
    """A copy of `fmu` whose modelDescription's DefaultExperiment element has `attributes` instead."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                start = data.index(b"<DefaultExperiment")
                end = data.index(b"/>", start) + 2
                data = data[:start] + f"<DefaultExperiment {attributes}/>".encode() + data[end:]
            target.writestr(info, data)
    return out
