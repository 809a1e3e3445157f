"""`cosim inspect SYS` (the flattened system, nothing instantiated) and `cosim pack SYS.ssd OUT.ssp`
(a self-contained archive that runs the same in our master and in fmpy.ssp)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from clutch_fmu.datafile import models_dir
from cosim import cli
from cosim.master.system import System

CLUTCH_LOOP = models_dir() / "systems" / "clutch_loop.ssd"
PLANT_MAP = {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}
H = 0.1  # s, the corpus' step


def inspect(capsys, *args: str) -> tuple[int, str, str]:
    status = cli.main(["inspect", *map(str, args)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_inspect_shows_the_c_plant_swapped_into_the_clutch_loop(fmu_dir, capsys):
    """The C plant (percent in, mm out) in place of the Python one: its links carry the unit conversions
    (1 -> %: scale 100, mm -> m: scale 0.001), a --start value and an FMU start name their origins."""
    status, out, err = inspect(
        capsys, CLUTCH_LOOP, "--replace", f"Controller={fmu_dir / 'TripleStepController.fmu'}",
        "--replace", f"Plant={fmu_dir / 'ClutchActuatorC.fmu'}",
        *[a for inner, outer in PLANT_MAP.items() for a in ("--map", f"{inner}={outer}")],
    )
    assert status == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("system ClutchLoop (") and "stop 1.25 s, base step 0.001 s" in lines[0]
    assert any(line.startswith("  Plant: ") and "ClutchActuatorC.fmu" in line and "step 0.001 s" in line
               for line in lines)
    assert any(line.startswith("  Controller: ") and "(model TripleStepController)" in line for line in lines)
    assert "  Controller.u [1] -> Plant.duty_percent [%]: scale 100, offset 0" in lines
    assert "  Plant.pos_mm [mm] -> Controller.position [m]: scale 0.001, offset 0" in lines
    assert "  position_ref [m] -> Controller.position_ref [m]: scale 1, offset 0" in lines
    assert "recorded by default: position, u" in lines
    assert any(line.endswith("(FMU start)") for line in lines)


def test_inspect_names_where_each_start_value_comes_from(corpus, capsys, tmp_path):
    """A binding's value names its .ssv file and line; --start and --parameters win over it, named so."""
    ssd = corpus("ssp_standard_adder")
    ssv = tmp_path / "more.ssv"
    ssv.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet version="1.0" name="p" '
                   'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"><ssv:Parameters>'
                   '<ssv:Parameter name="Gain2.k"><ssv:Real value="5"/></ssv:Parameter>'
                   '</ssv:Parameters></ssv:ParameterSet>\n')
    status, out, err = inspect(capsys, ssd, "--step", H, "--start", "Integrator.u=4", "--parameters", ssv)
    assert status == 0, err
    lines = out.splitlines()
    ssv_line = next(i for i, t in enumerate((ssd.parent / "resources" / "AdderOfGains.ssv").read_text()
                                            .splitlines(), 1) if '"Gain1.k"' in t)
    assert f"  Gain1.k = 2.0 ({ssd.parent / 'resources' / 'AdderOfGains.ssv'}:{ssv_line})" in lines
    assert f"  Gain2.k = 5.0 ({ssv})" in lines
    assert "  Integrator.u = 4.0 (--start)" in lines
    assert "  Adder.y [1] -> sum: scale 1, offset 0" in lines
    assert "  Integrator.y0 = 0.0 (FMU start)" in lines
    assert "recorded by default: sum" in lines


def test_inspect_of_a_bad_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.ssd"
    bad.write_text("<notssp/>")
    status, out, err = inspect(capsys, bad)
    assert status == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("cosim: error: ") and "bad.ssd" in err


def test_inspect_of_an_unknown_start_name_is_one_line(corpus, capsys):
    status, _, err = inspect(capsys, corpus("ssp_standard_adder"), "--step", H, "--start", "Nobody.k=1")
    assert status == 2 and len(err.splitlines()) == 1 and "Nobody.k" in err


def _pack(capsys, ssd: Path, out: Path) -> None:
    status = cli.main(["pack", str(ssd), str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err


def test_pack_runs_bit_for_bit_like_the_ssd(corpus, capsys, tmp_path):
    """The packed archive holds exactly the system file, the two FMUs (Gain used twice: once) and the
    .ssv, sources rewritten; it runs to the same array as the .ssd, bit for bit."""
    ssd = corpus("ssp_standard_adder")
    out = tmp_path / "packed" / "adder.ssp"
    out.parent.mkdir()
    out.write_text("an older file")  # replaced whole
    _pack(capsys, ssd, out)
    with zipfile.ZipFile(out) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/Adder.fmu",
                                        "resources/AdderOfGains.ssv", "resources/Gain.fmu",
                                        "resources/Integrator.fmu"]
        assert z.read("resources/Gain.fmu") == (ssd.parent / "resources" / "Gain.fmu").read_bytes()
    assert sorted(p.name for p in out.parent.iterdir()) == ["adder.ssp"]  # no temporary left

    def run(path: Path) -> np.ndarray:
        with System.load(path, step=H) as system:
            return system.run(1.0, record=["sum", "Gain2.y"]).data

    packed, original = run(out), run(ssd)
    assert packed.tobytes() == original.tobytes()
    np.testing.assert_allclose(packed["sum"], 2.0 + 3.0 * packed["time"], rtol=0, atol=1e-12)


def test_pack_of_a_folder_elsewhere_rewrites_the_sources(corpus, capsys, tmp_path):
    """FMUs beside and above the .ssd (../) come into resources/ under their own names; the rewritten
    .ssd names them there and fmpy.ssp.simulate_ssp runs the archive to its closed form."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    ssd = corpus("ssp_standard_adder")
    moved = tmp_path / "elsewhere" / "sys"
    moved.mkdir(parents=True)
    (moved.parent / "fmus").mkdir()
    for name in ("Gain", "Integrator", "Adder"):
        (moved.parent / "fmus" / f"{name}.fmu").write_bytes((ssd.parent / "resources" / f"{name}.fmu")
                                                             .read_bytes())
    (moved / "values.ssv").write_bytes((ssd.parent / "resources" / "AdderOfGains.ssv").read_bytes())
    text = ssd.read_text().replace('source="resources/AdderOfGains.ssv"', 'source="values.ssv"')
    (moved / "adder.ssd").write_text(text.replace('source="resources/', 'source="../fmus/'))
    out = tmp_path / "adder.ssp"
    _pack(capsys, moved / "adder.ssd", out)
    with zipfile.ZipFile(out) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/Adder.fmu", "resources/Gain.fmu",
                                        "resources/Integrator.fmu", "resources/values.ssv"]
        packed_ssd = z.read("SystemStructure.ssd").decode()
    assert "../fmus" not in packed_ssd and 'source="resources/values.ssv"' in packed_ssd
    data = simulate_ssp(str(out), stop_time=1.0, step_size=H,
                        parameter_set=read_ssv(str(moved / "values.ssv")))
    assert data["sum"][0] == 0.0  # fmpy exchanges after the step: two step delays (test_corpus.py)
    np.testing.assert_allclose(data["sum"][1:], 2.0 + 3.0 * (data["time"][1:] - H), rtol=0, atol=1e-12)
    with System.load(out, step=H) as system:
        ours = system.run(1.0, record=["sum"]).data
    np.testing.assert_allclose(ours["sum"], 2.0 + 3.0 * ours["time"], rtol=0, atol=1e-12)


def test_pack_packs_a_nested_system_file_as_an_archive_of_its_own(corpus, capsys, tmp_path):
    """A component whose source is another .ssd: it goes in as resources/NAME.ssp, itself packed (its
    FMUs and .ssv inside it), and the packed system runs exactly as the files it came from."""
    ssd = corpus("ssp_standard_adder")
    outer = ssd.parent / "outer.ssd"
    outer.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription version="1.0" '
                     'name="Outer" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">'
                     '<ssd:System name="Outer"><ssd:Elements><ssd:Component name="Inner" '
                     'source="SystemStructure.ssd"/></ssd:Elements></ssd:System></ssd:SystemStructureDescription>\n')
    out = tmp_path / "nested.ssp"
    _pack(capsys, outer, out)
    with zipfile.ZipFile(out) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/SystemStructure.ssp"]
        assert 'source="resources/SystemStructure.ssp"' in z.read("SystemStructure.ssd").decode()
        inner = tmp_path / "inner.ssp"
        inner.write_bytes(z.read("resources/SystemStructure.ssp"))
    with zipfile.ZipFile(inner) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/Adder.fmu",
                                        "resources/AdderOfGains.ssv", "resources/Gain.fmu",
                                        "resources/Integrator.fmu"]
    assert not list(tmp_path.glob(".nested.ssp.*"))  # no temporary left

    def run(path: Path) -> np.ndarray:
        with System.load(path, step=H) as system:
            return system.run(1.0, record=["Inner.Gain2.y"]).data

    packed, original = run(out), run(outer)
    assert packed.tobytes() == original.tobytes()
    assert np.ptp(packed["Inner.Gain2.y"]) > 0  # the nested system runs: a signal that moves


def test_inspect_of_an_archive_lists_its_warnings_on_stdout(corpus, capsys):
    """An .ssp with a variant: the reader's warning is in the output's warnings section (not twice on
    stderr)."""
    ssp = corpus("ssp_standard_adder", archive=True)
    with zipfile.ZipFile(ssp, "a") as z:
        z.writestr("Variant2.ssd", z.read("SystemStructure.ssd"))
    status, out, err = inspect(capsys, ssp, "--step", H)
    assert status == 0 and err == ""
    lines = out.splitlines()
    assert f"  Adder: {ssp}!resources/Adder.fmu (model Adder), step 0.1 s" in lines
    assert lines[lines.index("warnings (1):") + 1] == (
        f"  {ssp}: <SystemStructureDescription>: the archive holds variants (Variant2.ssd); only "
        "SystemStructure.ssd is run")


def test_the_packed_clutch_loop_runs_bit_for_bit_like_its_ssd(fmu_dir, capsys, tmp_path):
    """The shipped clutch loop (FMUs two folders up, ../../fmus/) packed: the same array, bit for bit."""
    systems = tmp_path / "models" / "systems"
    systems.mkdir(parents=True)
    ssd = systems / "clutch_loop.ssd"
    ssd.write_bytes(CLUTCH_LOOP.read_bytes())
    (tmp_path / "fmus").mkdir()
    for name in ("TripleStepController", "ClutchActuator"):
        (tmp_path / "fmus" / f"{name}.fmu").write_bytes((fmu_dir / f"{name}.fmu").read_bytes())
    out = tmp_path / "loop.ssp"
    _pack(capsys, ssd, out)
    with zipfile.ZipFile(out) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/ClutchActuator.fmu",
                                        "resources/TripleStepController.fmu"]

    def run(path: Path) -> np.ndarray:
        with System.load(path) as system:
            return system.run(0.2, inputs={"position_ref": lambda t: 0.005}).data

    packed, original = run(out), run(ssd)
    assert np.ptp(original["position"]) > 1e-4  # it moved
    assert packed.tobytes() == original.tobytes()


def test_inspect_marks_a_parameter_connection_and_the_value_it_gives(corpus, capsys):
    """OMSimulator's system parameter connector k (bound to 3) into gain.k: a parameter link with its
    value, and gain.k's start value named as coming from it (not the FMU's own start)."""
    status, out, err = inspect(capsys, corpus("oms_parameter_connection"), "--step", H)
    assert status == 0, err
    lines = out.splitlines()
    assert "  k -> gain.k [1]: scale 1, offset 0 (parameter, at initialization; value 3.0)" in lines
    assert "  gain.k = 3.0 (parameter connection from system parameter k)" in lines
    assert any("annotation type 'org.openmodelica' is not known" in line for line in lines)
