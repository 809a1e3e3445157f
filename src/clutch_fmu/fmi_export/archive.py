"""Reproducible FMU archives: sorted entries, fixed timestamps, a content digest for the GUID."""

from __future__ import annotations

import hashlib
import os
import threading
import zipfile
from pathlib import Path

FIXED_TIME = (2020, 1, 1, 0, 0, 0)


def content_digest(files: dict[str, bytes]) -> str:
    """sha256 over the archive's names and contents (it enters the GUID)."""
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
    return digest.hexdigest()


def write_archive(target: Path, files: dict[str, bytes]) -> Path:
    """A reproducible FMU archive: sorted entries, fixed timestamps; written aside, then moved in.

    The aside file is this process's own (`<name>.fmu.<pid>-<thread>.part`), so builders running at once (two
    sweep workers, two test workers finding the same FMU stale) never write into one file: each move
    is atomic and they write the same bytes."""
    partial = target.with_name(f"{target.name}.{os.getpid()}-{threading.get_ident()}.part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(files):
            entry = zipfile.ZipInfo(name, FIXED_TIME)
            entry.compress_type = zipfile.ZIP_DEFLATED
            entry.external_attr = (0o755 if name.endswith((".so", ".dll")) else 0o644) << 16
            archive.writestr(entry, files[name])
    partial.replace(target)
    return target
