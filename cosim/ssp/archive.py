"""Extracting untrusted zip archives (.fmu, .ssp) without letting them write outside the target.

Every member is checked before anything is written: no absolute paths, no `..`, no drive letters,
no symbolic links, at most `MAX_MEMBERS` members and `MAX_TOTAL_BYTES` uncompressed in all, and a
compression ratio below `MAX_RATIO` for large members (a zip bomb). Files are written one by one to
resolved paths inside the target; `zipfile.extractall` is not used.
"""

from __future__ import annotations

import contextlib
import stat
import zipfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path, PurePosixPath

from ..errors import SystemFileError

MAX_MEMBERS = 20_000
MAX_TOTAL_BYTES = 2 * 1024**3
MAX_RATIO = 1000
CHUNK = 1024**2  # [bytes] copied at a time


@contextlib.contextmanager
def member_errors(origin: Path, name: str) -> Iterator[None]:
    """Reading member `name`: a damaged member (a bad CRC, a lying size, a broken stream, an unsupported
    method, encryption) is one `SystemFileError` naming the archive and the member."""
    try:
        yield
    except SystemFileError:
        raise
    except zipfile.BadZipFile as exc:
        reason = "its data do not match the CRC-32 and size its header gives" if "CRC" in str(exc) else exc
        raise SystemFileError(origin, f"archive member '{name}' is damaged: {reason}") from None
    except (EOFError, zlib.error) as exc:
        raise SystemFileError(origin, f"archive member '{name}' is damaged: {exc or 'its data end early'}"
                              ) from None
    except NotImplementedError as exc:  # an unsupported compression method
        raise SystemFileError(origin, f"archive member '{name}' cannot be read: {exc}") from None
    except RuntimeError as exc:  # zipfile: an encrypted member without a password
        raise SystemFileError(origin, f"archive member '{name}' cannot be read: {exc}") from None


def read_checked(archive: zipfile.ZipFile, info: zipfile.ZipInfo, origin: Path) -> bytes:
    """Member `info`'s bytes (already within the size bounds of `check_members`), checked against the CRC
    and the size its header gives."""
    with member_errors(origin, info.filename):
        data = archive.read(info)
    _check_size(origin, info, len(data))
    return data


def _check_size(origin: Path, info: zipfile.ZipInfo, size: int) -> None:
    if size != info.file_size:
        raise SystemFileError(origin, f"archive member '{info.filename}' is damaged: it holds {size} bytes, "
                                      f"its header says {info.file_size}")


def open_archive(path: Path) -> zipfile.ZipFile:
    """The zip archive at `path`; a missing file, a directory or what is no zip: one `SystemFileError`."""
    try:
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise SystemFileError(path, "file not found") from None
    except IsADirectoryError:
        raise SystemFileError(path, "is a directory, not a zip archive") from None
    except (zipfile.BadZipFile, EOFError, ValueError):
        raise SystemFileError(path, "not a zip archive") from None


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
    with open_archive(path) as archive:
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
            size = 0
            with member_errors(path, info.filename), archive.open(info) as source, open(dest, "wb") as sink:
                while chunk := source.read(CHUNK):
                    size += len(chunk)
                    if size > info.file_size:  # zipfile stops at the header's size; a guard all the same
                        break
                    sink.write(chunk)
            _check_size(path, info, size)
            mode = (info.external_attr >> 16) & 0o777
            if mode:
                dest.chmod(mode | 0o600)
    return target


def read_member(path: Path, name: str, check_size: Callable[[int], None] | None = None) -> bytes:
    """One member's bytes (after the same member checks); `check_size(its size)` first, before it is read
    into memory, when given (it raises to refuse)."""
    with open_archive(path) as archive:
        check_members(archive, path)
        try:
            info = archive.getinfo(name)
        except KeyError:
            raise SystemFileError(path, f"archive has no '{name}'") from None
        if check_size is not None:
            check_size(info.file_size)
        return read_checked(archive, info, path)
