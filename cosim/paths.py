"""argparse `type=`s for paths: a directory where a file is expected (or a file where a folder is) is
refused at parse time, in argparse's one line that names the flag."""

from __future__ import annotations

import argparse
from pathlib import Path


def file_flag(text: str) -> Path:
    """A file to read or write: not an existing directory, and not under something that is no folder."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' is a directory, not a file")
    _parent_is_a_folder(text, path)
    return path


def folder_flag(text: str) -> Path:
    """An output folder: not an existing file, and not under something that is no folder."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' is a file, not a folder")
    _parent_is_a_folder(text, path)
    return path


def _parent_is_a_folder(text: str, path: Path) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"'{text}': '{parent}' is a file, not a folder")
            return
