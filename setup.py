"""setuptools hook (the project's metadata is in pyproject.toml): a built wheel carries the repository's
`models/` as `clutch_fmu/models/`, so an installed package finds its data (`clutch_fmu.datafile.models_dir`).

`models/` stays the one copy in the repository; an editable install reads it where it is.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

MODELS = Path(__file__).resolve().parent / "models"


class BuildPyWithModels(build_py):
    """build_py, then models/ copied into the built clutch_fmu package (not for an editable install)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "clutch_fmu" / "models"
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(MODELS, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithModels})
