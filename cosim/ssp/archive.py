"""Extracting untrusted zip archives (.fmu, .ssp) without letting them write outside the target.

Every member is checked before anything is written: no absolute paths, no `..`, no drive letters,
no symbolic links, at most `MAX_MEMBERS` members and `MAX_TOTAL_BYTES` uncompressed in all, and a
compression ratio below `MAX_RATIO` for large members (a zip bomb). Files are written one by one to
resolved paths inside the target; `zipfile.extractall` is not used.
"""

from __future__ import annotations

import shutil
import stat
import zipfile
from pathlib import Path, PurePosixPath

from ..errors import SystemFileError

MAX_MEMBERS = 20_000
MAX_TOTAL_BYTES = 2 * 1024**3
MAX_RATIO = 1000


def check_members(archive: zipfile.ZipFile, origin: Path) -> list[zipfile.ZipInfo]:
    members = archive.infolist()
    if len(members) > MAX_MEMBERS:
        raise SystemFileError(origin, f"archive has {len(members)} members (more than {MAX_MEMBERS})")
    total = 0
    for info in members:
        name = info.filename
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if name.startswith(("/", "\\")) or (parts and ":" in parts[0]) or ".." in parts:
            raise SystemFileError(origin, f"archive member '{name}' points outside the archive")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise SystemFileError(origin, f"archive member '{name}' is a symbolic link")
        total += info.file_size
        if total > MAX_TOTAL_BYTES:
            raise SystemFileError(origin, f"archive expands to more than {MAX_TOTAL_BYTES // 1024**3} GiB")
        if info.file_size > 1024**2 and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise SystemFileError(origin, f"archive member '{name}': compression ratio above {MAX_RATIO}")
    return members


def safe_extract(path: Path, target: Path) -> Path:
    """Extract the archive at `path` into `target` (created); return `target`."""
    try:
        archive = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise SystemFileError(path, "file not found") from None
    except zipfile.BadZipFile:
        raise SystemFileError(path, "not a zip archive") from None
    with archive:
        members = check_members(archive, path)
        root = target.resolve()
        root.mkdir(parents=True, exist_ok=True)
        for info in members:
            dest = (root / info.filename).resolve()
            if root not in dest.parents and dest != root:
                raise SystemFileError(path, f"archive member '{info.filename}' points outside the archive")
            if info.is_dir():
                dest.mkdir(parents=True, exist_ok=True)
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            with archive.open(info) as source, open(dest, "wb") as sink:
                shutil.copyfileobj(source, sink)
            mode = (info.external_attr >> 16) & 0o777
            if mode:
                dest.chmod(mode | 0o600)
    return target


def read_member(path: Path, name: str) -> bytes:
    """One member's bytes (after the same member checks)."""
    try:
        with zipfile.ZipFile(path) as archive:
            check_members(archive, path)
            try:
                return archive.read(name)
            except KeyError:
                raise SystemFileError(path, f"archive has no '{name}'") from None
    except FileNotFoundError:
        raise SystemFileError(path, "file not found") from None
    except zipfile.BadZipFile:
        raise SystemFileError(path, "not a zip archive") from None
