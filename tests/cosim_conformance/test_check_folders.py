"""`clutch-fmu check DIR`: a folder stands for the FMUs in it; an empty one is one clear line."""

from __future__ import annotations

import shutil

from clutch_fmu import cli


def test_a_folder_checks_every_fmu_in_it(tmp_path, actuator_mm_fmu, capsys):
    folder = tmp_path / "fmus"
    folder.mkdir()
    shutil.copy(actuator_mm_fmu, folder / "A.fmu")
    shutil.copy(actuator_mm_fmu, folder / "B.fmu")
    assert cli.main(["check", str(folder), "--static-only", "--no-waivers"]) == 0
    out = capsys.readouterr().out
    assert str(folder / "A.fmu") in out and str(folder / "B.fmu") in out


def test_a_folder_without_fmus_is_one_line(tmp_path, capsys):
    assert cli.main(["check", str(tmp_path), "--static-only"]) == 2
    assert capsys.readouterr().err == f"clutch-fmu: error: {tmp_path}: a folder with no *.fmu in it\n"
