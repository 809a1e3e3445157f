"""Bad input of every kind is ONE line naming the flag or file, the element and the reason, exit status 2
(issue 17, item 5): numbers that are NaN, infinite, beyond the master's nanosecond clock or a step that
is not positive, from flags, system files, FMU DefaultExperiments and parameter values; directories
where a file is expected; archive members with a bad CRC or a lying size; binaries that do not load.

Each case runs `cosim run` (or `clutch-fmu`) in-process and asserts the status and the exact stderr line.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from fmu_edit import with_default_experiment

from clutch_fmu import cli as clutch_cli
from cosim import cli
from cosim.master import fmu

from conftest import ROOT

LOOP_SSD = ROOT / "models" / "systems" / "clutch_loop.ssd"
REFERENCE_CSV = ROOT / "models" / "systems" / "clutch_reference.csv"
CLOCK = "is beyond the master's nanosecond clock (at most 9.2e+09 s)"


def loop_text(fmu_dir: Path) -> str:
    text = LOOP_SSD.read_text(encoding="utf-8")
    return text.replace('source="../../fmus/', f'source="{fmu_dir.resolve()}/')


def line_of(text: str, needle: str) -> int:
    assert text.count(needle) == 1, f"expected one {needle!r}"
    return text[: text.index(needle)].count("\n") + 1


def error_line(capsys, main, argv: list[str], prog: str = "cosim") -> str:
    """Run `main(argv)` expecting status 2; its one stderr line without `PROG: error: `."""
    capsys.readouterr()
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and captured.err.endswith("\n"), repr(captured.err)
    assert lines[0].startswith(f"{prog}: error: "), lines[0]
    assert not fmu.LIVE_INSTANCES
    return lines[0][len(f"{prog}: error: "):]


def run_argv(system: Path, out: Path, *extra: str) -> list[str]:
    return ["run", str(system), "--input", str(REFERENCE_CSV), "--out", str(out), *extra]


# -- 1. numbers from flags ------------------------------------------------------------------------
FLAG_CASES = {
    "stop nan": (["--stop-time", "nan"], "argument --stop-time: 'nan' is not a finite number"),
    "stop inf": (["--stop-time", "inf"], "argument --stop-time: 'inf' is not a finite number"),
    "stop -inf": (["--stop-time=-inf"], "argument --stop-time: '-inf' is not a finite number"),
    "stop 1e300": (["--stop-time", "1e300"], f"argument --stop-time: '1e300' {CLOCK}"),
    "stop 1e10": (["--stop-time", "1e10"], f"argument --stop-time: '1e10' {CLOCK}"),
    "start nan": (["--start-time", "NaN"], "argument --start-time: 'NaN' is not a finite number"),
    "start 1e300": (["--start-time", "1e300"], f"argument --start-time: '1e300' {CLOCK}"),
    "step nan": (["--step", "nan"], "argument --step: 'nan' is not a finite number"),
    "step negative": (["--step=-0.001"], "argument --step: '-0.001' is not a positive step"),
    "step zero": (["--step", "0"], "argument --step: '0' is not a positive step"),
    "step inf": (["--step", "inf"], "argument --step: 'inf' is not a finite number"),
    "record interval nan": (["--record-interval", "nan"],
                            "argument --record-interval: 'nan' is not a finite number"),
    "record interval negative": (["--record-interval=-1"],
                                 "argument --record-interval: '-1' is not a positive step"),
    "stop text": (["--stop-time", "soon"], "argument --stop-time: invalid float value: 'soon'"),
}


@pytest.mark.parametrize("case", sorted(FLAG_CASES))
def test_cosim_run_refuses_a_bad_number_flag(tmp_path, fmu_dir, capsys, case):
    extra, expected = FLAG_CASES[case]
    system = tmp_path / "loop.ssd"
    system.write_text(loop_text(fmu_dir), encoding="utf-8")
    out = tmp_path / "o.csv"
    message = error_line(capsys, cli.main, run_argv(system, out, *extra))
    assert message == f"{expected} (see `cosim run --help`)"
    assert not out.exists()


def test_cosim_inspect_refuses_a_bad_step(tmp_path, fmu_dir, capsys):
    system = tmp_path / "loop.ssd"
    system.write_text(loop_text(fmu_dir), encoding="utf-8")
    assert error_line(capsys, cli.main, ["inspect", str(system), "--step", "nan"]) == (
        "argument --step: 'nan' is not a finite number (see `cosim inspect --help`)")


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["demo", "--stop-time", "nan"], "argument --stop-time: 'nan' is not a finite number "
                                         "(see `clutch-fmu demo --help`)"),
        (["demo", "--stop-time", "1e300"], f"argument --stop-time: '1e300' {CLOCK} "
                                           "(see `clutch-fmu demo --help`)"),
        (["demo", "--duty", "inf"], "argument --duty: 'inf' is not a finite number "
                                    "(see `clutch-fmu demo --help`)"),
        (["analyze", "--position", "nan"], "argument --position: 'nan' is not a finite number "
                                           "(see `clutch-fmu analyze --help`)"),
    ],
    ids=["demo-stop-nan", "demo-stop-1e300", "demo-duty-inf", "analyze-position-nan"],
)
def test_clutch_fmu_refuses_a_bad_number_flag(tmp_path, monkeypatch, capsys, argv, expected):
    monkeypatch.chdir(tmp_path)
    assert error_line(capsys, clutch_cli.main, argv, prog="clutch-fmu") == expected
    assert list(tmp_path.iterdir()) == []


def test_the_python_api_refuses_the_same_numbers(tmp_path, fmu_dir):
    from cosim.errors import CosimError
    from cosim.master.system import System

    system_file = tmp_path / "loop.ssd"
    system_file.write_text(loop_text(fmu_dir), encoding="utf-8")
    with pytest.raises(CosimError) as info:
        System.load(system_file, step=float("nan"))
    assert str(info.value) == "step nan s is not a finite number"
    with System.load(system_file) as system:
        for kwargs, expected in [
            ({"stop_time": float("inf")}, "stop time inf s is not a finite number"),
            ({"stop_time": 1e300}, f"stop time 1e+300 s {CLOCK}"),
            ({"stop_time": 0.01, "start_time": float("nan")}, "start time nan s is not a finite number"),
            ({"stop_time": 0.01, "record_interval": -0.001},
             "record interval -0.001 s is not a positive step"),
        ]:
            with pytest.raises(CosimError) as info:
                system.run(inputs={"position_ref": 0.0}, out=tmp_path / "o.csv", **kwargs)
            assert str(info.value) == expected
    assert not fmu.LIVE_INSTANCES
    assert not (tmp_path / "o.csv").exists()


# -- 1. numbers from files ------------------------------------------------------------------------
EXPERIMENT = '<ssd:DefaultExperiment startTime="0.0" stopTime="1.25"/>'
HINT = '<osp:StepSizeHint value="0.001"/>'
MASS = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
        '<ssv:ParameterSet version="1.0" name="bad"><ssv:Parameters><ssv:Parameter name="mass">'
        '<ssv:Real value="{value}" unit="kg"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
        '</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
BASE_STEP = ('<ssd:DefaultExperiment startTime="0.0" stopTime="1.25"><ssd:Annotations>'
             '<ssc:Annotation type="com.opensimulationplatform">'
             '<osp:FixedStepAlgorithm baseStepSize="{value}"/>'
             '</ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>')

# (what to replace, its replacement, the element named in the line, the expected reason)
SSD_CASES = {
    "stopTime INF": (EXPERIMENT, '<ssd:DefaultExperiment startTime="0.0" stopTime="INF"/>',
                     "DefaultExperiment", "stopTime='INF' is not a finite number"),
    "stopTime -INF": (EXPERIMENT, '<ssd:DefaultExperiment startTime="0.0" stopTime="-INF"/>',
                      "DefaultExperiment", "stopTime='-INF' is not a finite number"),
    "stopTime NaN": (EXPERIMENT, '<ssd:DefaultExperiment startTime="0.0" stopTime="NaN"/>',
                     "DefaultExperiment", "stopTime='NaN' is not a finite number"),
    "stopTime 1e300": (EXPERIMENT, '<ssd:DefaultExperiment startTime="0.0" stopTime="1e300"/>',
                       "DefaultExperiment", f"stopTime='1e300' {CLOCK}"),
    "startTime NaN": (EXPERIMENT, '<ssd:DefaultExperiment startTime="NaN" stopTime="1.25"/>',
                      "DefaultExperiment", "startTime='NaN' is not a finite number"),
    "startTime -1e300": (EXPERIMENT, '<ssd:DefaultExperiment startTime="-1e300" stopTime="1.25"/>',
                         "DefaultExperiment", f"startTime='-1e300' {CLOCK}"),
    "baseStepSize NaN": (EXPERIMENT, BASE_STEP.format(value="NaN"), "FixedStepAlgorithm",
                         "baseStepSize='NaN' is not a finite number"),
    "baseStepSize negative": (EXPERIMENT, BASE_STEP.format(value="-0.001"), "FixedStepAlgorithm",
                              "baseStepSize='-0.001' is not a positive step"),
    "StepSizeHint INF": (HINT, '<osp:StepSizeHint value="INF"/>', "StepSizeHint",
                         "value='INF' is not a finite number"),
    "parameter NaN": ('name="Plant" source', "@mass:NaN", "Real", "parameter 'mass': value 'NaN' is not "
                                                                 "a finite number"),
    "parameter INF": ('name="Plant" source', "@mass:INF", "Real", "parameter 'mass': value 'INF' is not "
                                                                 "a finite number"),
}


def _edit_ssd(text: str, old: str, new: str) -> tuple[str, str]:
    """The edited system text and the text whose line the error names."""
    if new.startswith("@mass:"):
        head, plant = text.split('name="Plant" source', 1)
        binding = MASS.format(value=new.removeprefix("@mass:"))
        plant = plant.replace("<ssd:Annotations>", binding + "<ssd:Annotations>", 1)
        return head + 'name="Plant" source' + plant, binding
    if old == HINT:  # the second hint (the Plant's)
        first = text.index(HINT) + len(HINT)
        return text[:first] + text[first:].replace(HINT, new, 1), new
    assert text.count(old) == 1
    return text.replace(old, new), new


@pytest.mark.parametrize("case", sorted(SSD_CASES))
def test_a_bad_number_in_the_system_file_is_one_line(tmp_path, fmu_dir, capsys, case):
    old, new, element, reason = SSD_CASES[case]
    text, marker = _edit_ssd(loop_text(fmu_dir), old, new)
    system = tmp_path / "system.ssd"
    system.write_text(text, encoding="utf-8")
    line = line_of(text, marker)
    out = tmp_path / "o.csv"
    assert error_line(capsys, cli.main, run_argv(system, out)) == f"{system}:{line}: <{element}>: {reason}"
    assert not out.exists()



FMU_CASES = {
    "stopTime INF": ('stepSize="0.001" stopTime="INF"', "stopTime='INF' is not a finite number"),
    "stopTime 1e300": ('stepSize="0.001" stopTime="1e300"', f"stopTime='1e300' {CLOCK}"),
    "startTime NaN": ('stepSize="0.001" startTime="NaN"', "startTime='NaN' is not a finite number"),
    "stepSize -1": ('stepSize="-1"', "stepSize='-1' is not a positive step"),
    "tolerance NaN": ('stepSize="0.001" tolerance="NaN"', "tolerance='NaN' is not a finite number"),
}


@pytest.mark.parametrize("case", sorted(FMU_CASES))
def test_a_bad_number_in_an_fmu_default_experiment_is_one_line(tmp_path, fmu_dir, capsys, case):
    attributes, reason = FMU_CASES[case]
    plant = with_default_experiment(fmu_dir / "ClutchActuator.fmu", tmp_path / "Plant.fmu", attributes)
    text = loop_text(fmu_dir).replace(str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(plant))
    system = tmp_path / "system.ssd"
    system.write_text(text, encoding="utf-8")
    out = tmp_path / "o.csv"
    assert error_line(capsys, cli.main, run_argv(system, out)) == f"{plant}: DefaultExperiment {reason}"
    assert not out.exists()


# -- 2. a directory where a file is expected, a file where a folder is ------------------------------
@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["run", "@loop", "--stop-time", "0.01", "--input", "folder", "--out", "o.csv"],
         "argument --input: 'folder' is a directory, not a file (see `cosim run --help`)"),
        (["run", "@loop", "--stop-time", "0.01", "--input", "@ref", "--out", "folder"],
         "argument --out: 'folder' is a directory, not a file (see `cosim run --help`)"),
        (["run", "@loop", "--stop-time", "0.01", "--input", "@ref", "--out", "plain/o.csv"],
         "argument --out: 'plain/o.csv': 'plain' is a file, not a folder (see `cosim run --help`)"),
        (["run", "@loop", "--input", "@ref", "--parameters", "folder", "--out", "o.csv"],
         "argument --parameters: 'folder' is a directory, not a file (see `cosim run --help`)"),
        (["inspect", "@loop", "--parameters", "folder"],
         "argument --parameters: 'folder' is a directory, not a file (see `cosim inspect --help`)"),
        (["pack", "@loop", "folder"], "argument OUT.ssp: 'folder' is a directory, not a file "
                                      "(see `cosim pack --help`)"),
    ],
    ids=["run-input", "run-out", "run-out-under-a-file", "run-parameters", "inspect-parameters", "pack-out"],
)
def test_cosim_refuses_a_directory_where_a_file_is_expected(tmp_path, fmu_dir, monkeypatch, capsys, argv,
                                                            expected):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    (tmp_path / "plain").write_text("a file", encoding="utf-8")
    system = tmp_path / "loop.ssd"
    system.write_text(loop_text(fmu_dir), encoding="utf-8")
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [str(system) if a == "@loop" else str(REFERENCE_CSV) if a == "@ref" else a for a in argv]
    assert error_line(capsys, cli.main, argv) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert list((tmp_path / "folder").iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["run", "--out", "plain"], "argument --out: 'plain' is a file, not a folder "
                                    "(see `clutch-fmu run --help`)"),
        (["demo", "--out", "plain/demo"], "argument --out: 'plain/demo': 'plain' is a file, not a folder "
                                          "(see `clutch-fmu demo --help`)"),
        (["report", "--out", "plain"], "argument --out: 'plain' is a file, not a folder "
                                       "(see `clutch-fmu report --help`)"),
        (["build", "--out", "plain"], "argument --out: 'plain' is a file, not a folder "
                                      "(see `clutch-fmu build --help`)"),
    ],
    ids=["run", "demo-under-a-file", "report", "build"],
)
def test_clutch_fmu_refuses_a_file_where_a_folder_is_expected(tmp_path, monkeypatch, capsys, argv, expected):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "plain").write_text("a file", encoding="utf-8")
    assert error_line(capsys, clutch_cli.main, argv, prog="clutch-fmu") == expected
    assert [p.name for p in tmp_path.iterdir()] == ["plain"]
    assert (tmp_path / "plain").read_text(encoding="utf-8") == "a file"


# -- 3. archive members with a bad CRC or a lying size ----------------------------------------------
def damaged_copy(source: Path, out: Path, member: str, damage: str) -> Path:
    """A copy of the zip `source` with `member` stored uncompressed and damaged: 'crc' flips a byte of its
    data, 'smaller' / 'larger' make the central directory's size half / twice the true one."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == member:
                info.compress_type = zipfile.ZIP_STORED
            zout.writestr(info, data)
    raw = bytearray(out.read_bytes())
    with zipfile.ZipFile(out) as z:
        info = z.getinfo(member)
    name = member.encode()
    if damage == "crc":
        start = info.header_offset
        name_len, extra_len = int.from_bytes(raw[start + 26:start + 28], "little"), int.from_bytes(
            raw[start + 28:start + 30], "little")
        raw[start + 30 + name_len + extra_len + info.file_size // 2] ^= 0xFF
    else:
        entry = raw.index(b"PK\x01\x02")  # the central directory's first entry
        while raw[entry + 46:entry + 46 + len(name)] != name:
            entry = raw.index(b"PK\x01\x02", entry + 4)
        size = info.file_size // 2 if damage == "smaller" else info.file_size * 2
        raw[entry + 24:entry + 28] = size.to_bytes(4, "little")
    out.write_bytes(bytes(raw))
    return out


CRC = "its data do not match the CRC-32 and size its header gives"
LIE = "it holds {size} bytes, its header says {lie}"
ARCHIVE_CASES = {
    "modelDescription crc": ("modelDescription.xml", "crc", CRC),
    "modelDescription smaller": ("modelDescription.xml", "smaller", CRC),
    "modelDescription larger": ("modelDescription.xml", "larger", LIE),
    "binary crc": ("binaries/linux64/ClutchActuator.so", "crc", CRC),
    "binary smaller": ("binaries/linux64/ClutchActuator.so", "smaller", CRC),
    "binary larger": ("binaries/linux64/ClutchActuator.so", "larger", LIE),
}


@pytest.mark.parametrize("case", sorted(ARCHIVE_CASES))
def test_a_damaged_fmu_member_is_one_line(tmp_path, fmu_dir, capsys, case):
    member, damage, reason = ARCHIVE_CASES[case]
    source = fmu_dir / "ClutchActuator.fmu"
    plant = damaged_copy(source, tmp_path / "Plant.fmu", member, damage)
    with zipfile.ZipFile(source) as z:
        size = z.getinfo(member).file_size
    text = loop_text(fmu_dir).replace(str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(plant))
    system = tmp_path / "system.ssd"
    system.write_text(text, encoding="utf-8")
    out = tmp_path / "o.csv"
    expected = f"{plant}: archive member '{member}' is damaged: " + reason.format(size=size, lie=size * 2)
    assert error_line(capsys, cli.main, run_argv(system, out, "--stop-time", "0.01")) == expected
    assert not out.exists()


@pytest.mark.parametrize("damage", ["crc", "larger"])
def test_a_damaged_ssp_member_is_one_line(tmp_path, fmu_dir, capsys, damage):
    text = loop_text(fmu_dir)
    ssp = tmp_path / "loop.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", text)
    damaged = damaged_copy(ssp, tmp_path / "damaged.ssp", "SystemStructure.ssd", damage)
    size = len(text.encode())
    reason = CRC if damage == "crc" else f"it holds {size} bytes, its header says {size * 2}"
    out = tmp_path / "o.csv"
    assert error_line(capsys, cli.main, run_argv(damaged, out, "--stop-time", "0.01")) == (
        f"{damaged}: archive member 'SystemStructure.ssd' is damaged: {reason}")
    assert not out.exists()


# -- 4. a binary that cannot be loaded --------------------------------------------------------------
BINARY = "binaries/linux64/ClutchActuator.so"


def _garbage(data: bytes) -> bytes:
    return b"this is not a shared library\n" * 100


def _truncated(data: bytes) -> bytes:
    return data[: len(data) // 2]


def _truncated_without_section_headers(data: bytes) -> bytes:
    """Half the library, e_shoff and e_shnum zeroed: only the loaded segments run past the end (the case
    dlopen maps beyond the end of the file: SIGBUS)."""
    cut = bytearray(data[: len(data) // 2])
    cut[40:48], cut[60:62] = bytes(8), bytes(2)
    return bytes(cut)


def _elf32(data: bytes) -> bytes:
    return data[:4] + b"\x01" + data[5:]


def _executable(data: bytes) -> bytes:
    return data[:16] + (2).to_bytes(2, "little") + data[18:]


def _other_machine(data: bytes) -> bytes:
    return data[:18] + (40).to_bytes(2, "little") + data[20:]  # ARM (32-bit)


def _bad_ident_version(data: bytes) -> bytes:  # passes our checks: dlopen refuses it
    return data[:6] + b"\x00" + data[7:]


BINARY_CASES = {
    "garbage": (_garbage, "is not an ELF shared library (no ELF header)"),
    "empty": (lambda data: b"", "is not an ELF shared library (no ELF header)"),
    "truncated": (_truncated, "is truncated: its section headers end at byte {size}, "
                              "the file has {half} bytes"),
    "truncated segments": (_truncated_without_section_headers,
                           "is truncated: its segment {segment} ends at byte {end}, "
                           "the file has {half} bytes"),
    "32-bit": (_elf32, "is not a 64-bit little-endian ELF library (not linux64)"),
    "executable": (_executable, "is not a shared library (ELF type 2)"),
    "other machine": (_other_machine, "is built for another machine (ELF machine 40, "
                                      "this one is {machine})"),
    "dlopen refuses": (_bad_ident_version, "cannot be loaded: ELF file version ident does not match "
                                           "current one"),
}


def _first_segment_past(data: bytes, size: int) -> tuple[int, int]:
    """(index, end) of the first PT_LOAD/PT_DYNAMIC segment of `data` that ends past `size` bytes."""
    import struct

    phoff, = struct.unpack_from("<Q", data, 32)
    phnum, = struct.unpack_from("<H", data, 56)
    for k in range(phnum):
        p_type, _, p_offset, _, _, p_filesz = struct.unpack_from("<IIQQQQ", data, phoff + 56 * k)
        if p_type in (1, 2) and p_offset + p_filesz > size:
            return k, p_offset + p_filesz
    raise AssertionError("no segment past the cut")


@pytest.mark.parametrize("case", sorted(BINARY_CASES))
def test_a_binary_that_cannot_be_loaded_is_one_line(tmp_path, fmu_dir, capsys, case):
    import platform

    from cosim.fmi.instance import ELF_MACHINES

    damage, reason = BINARY_CASES[case]
    source = fmu_dir / "ClutchActuator.fmu"
    plant = tmp_path / "Plant.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(plant, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == BINARY:
                original, data = data, damage(data)
            zout.writestr(info, data)
    segment, end = _first_segment_past(original, len(original) // 2)
    reason = reason.format(size=len(original), half=len(original) // 2, segment=segment, end=end,
                           machine=ELF_MACHINES.get(platform.machine().lower()))
    text = loop_text(fmu_dir).replace(str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(plant))
    system = tmp_path / "system.ssd"
    system.write_text(text, encoding="utf-8")
    out = tmp_path / "o.csv"
    cwd = Path.cwd()
    assert error_line(capsys, cli.main, run_argv(system, out, "--stop-time", "0.01")) == (
        f"{plant}: binary {BINARY} {reason}")
    assert Path.cwd() == cwd  # fmpy's chdir into the (removed) library folder undone


def test_a_bad_number_in_a_parameter_file_is_one_line(tmp_path, fmu_dir, capsys):
    ssv = tmp_path / "bad.ssv"
    ssv.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet '
                   'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                   'version="1.0" name="bad">\n<ssv:Parameters><ssv:Parameter name="Plant.mass">\n'
                   '<ssv:Real value="INF" unit="kg"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>\n',
                   encoding="utf-8")
    system = tmp_path / "loop.ssd"
    system.write_text(loop_text(fmu_dir), encoding="utf-8")
    out = tmp_path / "o.csv"
    assert error_line(capsys, cli.main, run_argv(system, out, "--parameters", str(ssv))) == (
        f"{ssv}:4: <Real>: parameter 'Plant.mass': value 'INF' is not a finite number")
    assert not out.exists()
