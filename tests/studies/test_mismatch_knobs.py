"""Every knob of `Mismatch` (studies/mismatch.py): parsed from --mismatch, applied to the plant's
parameters as its kind says, named in the label and the folder slug, refused with a one-line message
naming it; the sweep files take the same knobs (sweep_spec.PARAMETERS) and their Monte Carlo streams
stay each parameter's own."""

from __future__ import annotations

import pytest

from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.studies.experiment import Mismatch
from clutch_fmu.studies.mismatch import FRICTION_KEYS, KNOBS
from clutch_fmu.studies.report import mismatch_slug
from clutch_fmu.studies.sweep import plan_jobs
from clutch_fmu.studies.sweep_spec import PARAMETERS, load_spec, mismatch_of

NOMINAL = load_actuator()
EVERY = "mass=+20%,friction=-50%,vbat=10,spring=x1.1,inductance=+30%,resistance=+35%,inertia=-10%," \
        "lead=+5%,kt=-3%,kv=+2.5%"


def test_every_knob_parses_and_changes_its_parameters_as_its_kind_says():
    m = Mismatch.parse(EVERY, battery_measured=False)
    assert (m.mass, m.friction, m.battery_voltage, m.spring_scale, m.inductance) == \
        (0.2, -0.5, 10.0, 1.1, 0.3)
    assert (m.resistance, m.inertia, m.lead, m.torque_constant, m.back_emf_constant) == \
        pytest.approx((0.35, -0.1, 0.05, -0.03, 0.025), rel=1e-15)
    p = m.apply(NOMINAL)
    n = NOMINAL
    assert p.armature_resistance == pytest.approx(1.35 * n.armature_resistance, rel=1e-15)
    assert p.mass == pytest.approx(1.2 * n.mass, rel=1e-15)
    assert p.rotor_inertia == pytest.approx(1.2 * 0.9 * n.rotor_inertia, rel=1e-15)  # mass and inertia
    assert p.screw_lead == pytest.approx(1.05 * n.screw_lead, rel=1e-15)
    assert p.torque_constant == pytest.approx(0.97 * n.torque_constant, rel=1e-15)
    assert p.back_emf_constant == pytest.approx(1.025 * n.back_emf_constant, rel=1e-15)
    assert p.inductance == pytest.approx(1.3 * n.inductance, rel=1e-15)
    assert p.battery_voltage == 10.0 and p.spring_scale == 1.1
    assert all(getattr(p, k) == pytest.approx(0.5 * getattr(n, k), rel=1e-15) for k in FRICTION_KEYS)
    untouched = set(n.values()) - {name for knob in KNOBS for name in knob.parameters}
    assert untouched and all(getattr(p, k) == getattr(n, k) for k in untouched)  # spring_c*, v_eps
    # the plant's map follows the resistance: +35 % of the ohmic part, the brush drop kept
    assert p.voltage_map(20.0)[0] == pytest.approx(n.voltage_map(20.0)[0] + 0.35 * 0.15 * 20.0, rel=1e-14)


def test_the_label_and_the_folder_name_every_knob():
    m = Mismatch.parse(EVERY, battery_measured=False)
    assert m.label() == ("mass +20%, friction -50%, vbat 10 V (unknown), spring x1.1, inductance +30%, "
                         "resistance +35%, inertia -10%, lead +5%, kt -3%, kv +2.5%")
    assert mismatch_slug(m) == ("mass+20-friction-50-vbat10-unknown-springx1.1-inductance+30-resistance+35-"
                                "inertia-10-lead+5-kt-3-kv+2.5")
    assert Mismatch().label() == "nominal" and mismatch_slug(Mismatch()) == "nominal"
    assert Mismatch.parse("resistance=+35%,inertia=+10%").label() == "resistance +35%, inertia +10%"
    # distinct mismatches get distinct folders (the spring and inductance were left out before)
    assert len({mismatch_slug(Mismatch.parse(t)) for t in ("spring=x1.1", "inductance=+20%", "")}) == 3


@pytest.mark.parametrize("text, message", [
    ("resistance=35", "'resistance=35': write resistance=..% (e.g. resistance=+20%)"),
    ("inertia", "'inertia' is not one of mass=..%, friction=..%"),
    ("weight=+5%", "'weight=+5%' is not one of"),
    ("kt=+1%,kt=+2%", "'kt' given twice"),
    ("vbat=twelve", "'vbat=twelve': write vbat=..V"),
    ("spring=1.1", "'spring=1.1': write spring=x.. (or ..%)"),
])
def test_a_bad_knob_is_one_line_naming_it(text, message):
    with pytest.raises(ParameterError) as info:
        Mismatch.parse(text)
    assert str(info.value).startswith("--mismatch: ") and message in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text, parameter", [("resistance=-100%", "armature_resistance"),
                                             ("lead=-120%", "screw_lead"), ("kv=-100%", "back_emf_constant"),
                                             ("spring=x0", "spring_scale")])
def test_a_value_out_of_range_names_the_plant_parameter(text, parameter):
    with pytest.raises(ParameterError, match=rf"^plant mismatch: \[{parameter}\] must be > 0"):
        Mismatch.parse(text).apply(NOMINAL, "plant mismatch")


def test_the_sweep_keys_are_the_knobs():
    assert list(PARAMETERS) == [k.field for k in KNOBS]
    assert {"resistance", "inertia", "lead", "torque_constant", "back_emf_constant"} <= set(PARAMETERS)


def _spec(tmp_path, name: str, parameters: str):
    path = tmp_path / f"{name}.toml"
    path.write_text('kind = "monte-carlo"\nsamples = 5\nseed = 19\nscenarios = ["step-11-12"]\n'
                    'controllers = ["default"]\n' + parameters)
    return load_spec(path)


MASS = '[parameters.mass]\nunit = "%"\ndistribution = "uniform"\nlow = -20\nhigh = 20\n'
RESISTANCE = '[parameters.resistance]\nunit = "%"\ndistribution = "uniform"\nlow = -35\nhigh = 35\n'
INERTIA = '[parameters.inertia]\nunit = "%"\ndistribution = "normal"\nmean = 0\nstd = 5\n'


def test_a_sweep_over_the_new_knobs_plans_their_mismatches(tmp_path):
    alone = _spec(tmp_path, "alone", MASS)
    spec = _spec(tmp_path, "more", MASS + RESISTANCE + INERTIA)
    points = spec.points()
    assert [p["mass"] for p in points] == [p["mass"] for p in alone.points()]  # its own stream
    assert all(-0.35 <= p["resistance"] < 0.35 for p in points) and len({p["inertia"] for p in points}) == 5
    for job, point in zip(plan_jobs(spec, tmp_path), points, strict=True):
        assert job.mismatch == mismatch_of(point, True)
        assert (job.mismatch.resistance, job.mismatch.inertia) == (point["resistance"], point["inertia"])
        assert job.values["lead"] == 0.0 and job.values["battery_voltage"] == NOMINAL.battery_voltage
        plant = job.mismatch.apply(NOMINAL)
        assert plant.armature_resistance == pytest.approx(0.15 * (1 + point["resistance"]), rel=1e-15)
        assert plant.rotor_inertia == pytest.approx(
            NOMINAL.rotor_inertia * (1 + point["mass"]) * (1 + point["inertia"]), rel=1e-15)


def test_a_sweep_key_in_the_wrong_unit_is_refused(tmp_path):
    with pytest.raises(ParameterError, match=r"key 'parameters.resistance.unit' must be '%', got 'Ohm'"):
        _spec(tmp_path, "bad", RESISTANCE.replace('unit = "%"', 'unit = "Ohm"'))


def test_the_cli_refuses_a_bad_knob_in_one_line_and_names_the_good_ones(tmp_path, fmu_dir, capsys,
                                                                         monkeypatch):
    from clutch_fmu import cli

    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "step-11-12", "--mismatch", "resistance=35", "--fmus", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert err == ("clutch-fmu: error: --mismatch: 'resistance=35': write resistance=..% "
                   "(e.g. resistance=+20%)\n")
    assert cli.main(["run", "step-11-12", "--mismatch", "resistance=+35%,inertia=+10%",
                     "--fmus", str(fmu_dir), "--out", "r"]) == 0
    assert capsys.readouterr().out.startswith("step-11-12, controller default, plant resistance +35%, "
                                              "inertia +10%\n")
    assert '"mismatch": "resistance +35%, inertia +10%"' in (tmp_path / "r" / "metrics.json").read_text()
