"""The SSP corpus: system files written the way OMSimulator, easySSP, a Modelica tool's SSP export, the
SSP standard's examples / fmpy's SSP tests, libcosim (OSP) and Ecos' sspgen write theirs, run through
the master, each against its answer in closed form (and, where one can load the file, against an
independent host: libcosim's own SSP reader, fmpy.ssp.simulate_ssp). Each case folder's
SystemStructure.ssd says in its opening comment whose habits it follows and what the answer is.

The blocks (tests/cfmu_blocks) are exact over a step for held inputs, so with a constant input the
answers do not depend on the master's algorithm: a gain of a start value into an integrator is a ramp."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from cosim.errors import CosimError
from cosim.master.system import System
from cosim.ssp.xmlsafe import validate

H = 0.1  # s, the step of every case but osp_counter_integer
HERE = Path(__file__).resolve().parent
SCHEMAS = {".ssd": "SystemStructureDescription.xsd", ".ssv": "SystemStructureParameterValues.xsd",
           ".ssm": "SystemStructureParameterMapping.xsd"}


def run(ssd: Path, record: list[str], stop: float = 1.0, step: float | None = H, **kw) -> np.ndarray:
    with System.load(ssd, step=step) as system:
        return system.run(stop, record=record, **kw).data


def ramp(data: np.ndarray, name: str, start: float, slope: float) -> None:
    """`name` is start + slope * t at every recorded time."""
    np.testing.assert_allclose(data[name], start + slope * data["time"], rtol=0, atol=1e-12)


def test_the_corpus_has_its_cases():
    cases = sorted(p.name for p in HERE.iterdir() if (p / "SystemStructure.ssd").is_file())
    assert len(cases) >= 15
    tests = {name.removeprefix("test_") for name in globals() if name.startswith("test_")}
    assert [c for c in cases if not any(t.startswith(c) for t in tests)] == []  # one test per case at least


@pytest.mark.parametrize("path", sorted(p for p in HERE.rglob("*") if p.suffix in SCHEMAS),
                         ids=lambda p: str(p.relative_to(HERE)))
def test_every_ssp_1_0_file_conforms_to_its_schema(path):
    """The SSP 1.0 files against fmpy's SSP 1.0 schemas; the 2.0 ones declare 2.0 (checked against the
    SSP 2.0 schemas of pyssp-standard when written; the master checks them once it reads 2.0)."""
    root = etree.parse(str(path)).getroot()
    assert root.get("version") in ("1.0", "2.0")
    if root.get("version") == "1.0":
        validate(root, SCHEMAS[path.suffix], path)


# -- OMSimulator ------------------------------------------------------------------------------------
def test_oms_gain_integrator(corpus):
    data = run(corpus("oms_gain_integrator"), ["integrator.y", "gain.y"])
    assert len(data) == 11
    ramp(data, "integrator.y", 0.0, 2.5)
    np.testing.assert_array_equal(data["gain.y"], 2.5)


@pytest.mark.hosts("libcosim")
def test_oms_gain_integrator_in_libcosim(corpus):
    """libcosim's SSP reader takes OMSimulator's file too (the oms: annotations are not its own)."""
    judge = libcosim(corpus("oms_gain_integrator"), H, [("integrator", "y")])
    np.testing.assert_allclose(judge["integrator.y"], 2.5 * judge["time"], rtol=0, atol=1e-12)


def test_oms_nested_systems(corpus):
    data = run(corpus("oms_nested_systems"), ["integrator.y", "sc.gain.y"])
    ramp(data, "integrator.y", 0.0, -0.5)  # the sub-system's binding reached the gain
    np.testing.assert_array_equal(data["sc.gain.y"], -0.5)


def test_oms_v2(corpus):
    ramp(run(corpus("oms_v2"), ["integrator.y"]), "integrator.y", 0.0, 2.5)


def test_oms_end_to_start(corpus):
    ramp(run(corpus("oms_end_to_start"), ["integrator.y"]), "integrator.y", 0.0, 2.5)


def test_oms_parameter_connection(corpus):
    ramp(run(corpus("oms_parameter_connection"), ["integrator.y"]), "integrator.y", 0.0, 3.0)


def test_oms_suppress_unit_conversion(corpus):
    ramp(run(corpus("oms_suppress_unit_conversion"), ["position.y"]), "position.y", 0.0, 4.0)


def test_oms_two_connections_one_input(corpus):
    with pytest.raises(CosimError, match=r"(?s)gain\.y.*gain2\.y|gain2\.y.*gain\.y"):
        System.load(corpus("oms_two_connections_one_input"), step=H).close()


# -- easySSP ----------------------------------------------------------------------------------------
def test_easyssp_v1_ssv(corpus):
    ramp(run(corpus("easyssp_v1_ssv"), ["Integrator.y"]), "Integrator.y", -1.0, 0.75)


def test_easyssp_v1_ssm(corpus):
    ramp(run(corpus("easyssp_v1_ssm"), ["Integrator.y"]), "Integrator.y", -1.0, 0.75)


def test_easyssp_v2_ssm(corpus):
    ramp(run(corpus("easyssp_v2_ssm"), ["Adder.y"]), "Adder.y", 0.1, 10.0)


def test_easyssp_v2_archive(corpus):
    ramp(run(corpus("easyssp_v2_archive", archive=True), ["Integrator.y"]), "Integrator.y", -1.0, 0.75)


def test_mixed_versions(corpus):
    ramp(run(corpus("mixed_versions"), ["Integrator.y"]), "Integrator.y", -1.0, 0.75)


# -- a Modelica tool's SSP export (Dymola-like) -------------------------------------------------------
def test_dymola_mm_units(corpus):
    data = run(corpus("dymola_mm_units"), ["Position.y", "Speed.y"])
    ramp(data, "Position.y", 10.0, 4.0)  # m/s -> mm/s: x 1000; y0 = 0.01 m bound -> 10 mm
    np.testing.assert_allclose(data["Speed.y"], 0.004, rtol=0, atol=1e-18)


def test_dymola_boolean_one(corpus):
    ramp(run(corpus("dymola_boolean_one"), ["Position.y"]), "Position.y", 10.0, -4.0)


def test_dymola_fmu_default_step(corpus):
    with System.load(corpus("dymola_fmu_default_step")) as system:
        result = system.run(1.0, record=["Position.y"])
    assert result.steps == 10
    ramp(result.data, "Position.y", 10.0, 4.0)


# -- the SSP standard's examples / fmpy's SSP tests: an .ssp, and fmpy.ssp as a second host ------------
def test_ssp_standard_adder(corpus):
    ssp = corpus("ssp_standard_adder", archive=True)
    ramp(run(ssp, ["sum"]), "sum", 2.0, 3.0)


def test_ssp_standard_adder_in_fmpy(corpus, tmp_path):
    """fmpy.ssp.simulate_ssp on the same archive: it ignores ParameterBindings (the .ssv goes in as its
    parameter_set), starts every connector at 0 and exchanges after all FMUs stepped, each row holding
    the values after the step from its time: sum = 0, then 2 + 3 (t - h) — the same system, one chain
    of two step delays through Gain2 and the Adder."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    ssp = corpus("ssp_standard_adder", archive=True)
    parameters = read_ssv(str(HERE / "ssp_standard_adder" / "resources" / "AdderOfGains.ssv"))
    data = simulate_ssp(str(ssp), stop_time=1.0, step_size=H, parameter_set=parameters)
    assert data["sum"][0] == 0.0
    np.testing.assert_allclose(data["sum"][1:], 2.0 + 3.0 * (data["time"][1:] - H), rtol=0, atol=1e-12)


def test_default_namespace(corpus):
    ramp(run(corpus("default_namespace"), ["sum"]), "sum", 2.0, 0.5)


# -- libcosim / OSP and Ecos' sspgen --------------------------------------------------------------------
def libcosim(ssd: Path, step: float, record: list[tuple[str, str]]) -> dict[str, np.ndarray]:
    from libcosim_host import run_libcosim_ssp

    return run_libcosim_ssp(ssd.parent, {}, step, 1.0, record)


def test_osp_linear_transformation(corpus):
    ramp(run(corpus("osp_linear_transformation"), ["Integrator.y"], step=None), "Integrator.y", 2.0, 6.5)


@pytest.mark.hosts("libcosim")
def test_osp_linear_transformation_in_libcosim(corpus):
    judge = libcosim(corpus("osp_linear_transformation"), H, [("Integrator", "y")])
    np.testing.assert_allclose(judge["Integrator.y"], 2.0 + 6.5 * judge["time"], rtol=0, atol=1e-12)


def test_osp_counter_integer(corpus):
    data = run(corpus("osp_counter_integer"), ["Counter.n_real"], step=None)  # 0.05 s from the hints
    np.testing.assert_array_equal(data["Counter.n_real"], 5 + 3 * np.arange(21))


@pytest.mark.hosts("libcosim")
def test_osp_counter_integer_in_libcosim(corpus):
    judge = libcosim(corpus("osp_counter_integer"), 0.05, [("Counter", "n"), ("Counter", "n_real")])
    np.testing.assert_array_equal(judge["Counter.n"], 5 + 3 * np.arange(21))
    np.testing.assert_array_equal(judge["Counter.n_real"], judge["Counter.n"])


def test_osp_threshold_level(corpus):
    data = run(corpus("osp_threshold_level"), ["Detector.level", "Ramp.y"], step=None)
    ramp(data, "Ramp.y", 0.0, 1.0)
    np.testing.assert_array_equal(data["Detector.level"], (np.arange(11) >= 5).astype(float))  # t >= 0.5


@pytest.mark.hosts("libcosim")
def test_osp_threshold_level_in_libcosim(corpus):
    """libcosim exchanges after every instance stepped (Jacobi) and samples before the exchange: the
    detector sees the ramp one step late and switches at t = 0.6."""
    judge = libcosim(corpus("osp_threshold_level"), H, [("Detector", "level")])
    np.testing.assert_array_equal(judge["Detector.level"], (np.arange(11) >= 6).astype(float))


def test_osp_integer_exchange(corpus):
    data = run(corpus("osp_integer_exchange"), ["CounterB.total_real", "CounterB.total", "CounterA.n"],
               step=None)
    k = np.arange(11)
    np.testing.assert_array_equal(data["CounterA.n"], 2 * k)
    np.testing.assert_array_equal(data["CounterB.total"], 100 + 3 * k)
    np.testing.assert_array_equal(data["CounterB.total_real"], 100 + 3 * k)


@pytest.mark.hosts("libcosim")
def test_osp_integer_exchange_in_libcosim(corpus):
    """libcosim (Jacobi, sampled before the exchange): CounterB sees CounterA's count one step late."""
    judge = libcosim(corpus("osp_integer_exchange"), H, [("CounterB", "total"), ("CounterB", "total_real")])
    k = np.arange(11)
    np.testing.assert_array_equal(judge["CounterB.total"], np.where(k == 0, 100, 100 + 3 * k - 2))
    np.testing.assert_array_equal(judge["CounterB.total_real"], judge["CounterB.total"])


def test_osp_boolean_exchange(corpus):
    data = run(corpus("osp_boolean_exchange"), ["Early.above", "Late.above", "Late.level"], step=None)
    t = np.round(data["time"], 9)
    np.testing.assert_array_equal(data["Early.above"], t > 0.45)
    np.testing.assert_array_equal(data["Late.above"], (t > 0.75) != (t > 0.45))
    np.testing.assert_array_equal(data["Late.level"], ((t > 0.75) != (t > 0.45)).astype(float))


@pytest.mark.hosts("libcosim")
def test_osp_boolean_exchange_in_libcosim(corpus):
    """libcosim: Late sees the ramp one step late and Early's output, itself a step late, one more:
    Late.level(t_k) = (t_(k-1) > 0.75) xor (t_(k-2) > 0.45) = 1 at t = 0.7 and 0.8 only."""
    judge = libcosim(corpus("osp_boolean_exchange"), H, [("Late", "level")])
    np.testing.assert_array_equal(judge["Late.level"], np.isin(np.arange(11), (7, 8)).astype(float))


def test_osp_real_into_integer(corpus):
    with pytest.raises(CosimError, match="increment"):
        System.load(corpus("osp_real_into_integer")).close()


def test_sspgen_input_start(corpus):
    data = run(corpus("sspgen_input_start"), ["FMU2.y", "FMU3.n_real"])
    ramp(data, "FMU2.y", 0.0, 3.0)  # the bound input start u = 2, through factor 1.5
    np.testing.assert_array_equal(data["FMU3.n_real"], 7 + np.arange(11))


@pytest.mark.hosts("libcosim")
def test_sspgen_input_start_in_libcosim(corpus):
    judge = libcosim(corpus("sspgen_input_start"), H, [("FMU2", "y"), ("FMU3", "n_real")])
    np.testing.assert_allclose(judge["FMU2.y"], 3.0 * judge["time"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(judge["FMU3.n_real"], 7 + np.arange(11))
