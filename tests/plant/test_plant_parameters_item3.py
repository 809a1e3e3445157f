"""The plant parameters of issue 19 item 3 against closed forms: the armature resistance shifts va(x3)
by (R - R_table) x3 (the brush drop kept), the held current balancing a load is va^-1(vbat u) of that
map, the no-load speed is vbat u h / (2 pi Kv), spring_scale multiplies Fs with x0 unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_fmu.datafile import models_dir
from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.actuator import DEFAULT_TOLERANCES, ActuatorPlant
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.plant.spring import SpringLoad
from clutch_fmu.plant.voltage_map import VoltageMap

NOMINAL = load_actuator()
TABLE = NOMINAL.voltage_map
BRUSH_DROP, BRUSH_CURRENT = 0.6, 0.5  # V, A: the table's generator, va_map.csv's comment


def test_the_table_is_its_own_resistance_and_the_nominal_map():
    assert TABLE.resistance == 0.15  # the end slopes of R i + 0.6 tanh(i / 0.5) at +-100 A
    assert NOMINAL.armature_resistance == TABLE.resistance
    assert TABLE.with_resistance(0.15) is TABLE  # the nominal plant is the table, bit for bit


@pytest.mark.parametrize("resistance", [0.0975, 0.2025, 0.6])  # -35 %, +35 %, x4
def test_the_winding_map_is_the_table_plus_the_ohmic_difference(resistance):
    shifted = NOMINAL.replace(armature_resistance=resistance).voltage_map
    assert shifted.resistance == resistance
    # knots, between them, outside the table
    for i in [-150.0, -100.0, -7.3, -0.4, 0.0, 0.013, 0.37, 1.9, 12.5, 99.0, 140.0]:
        v, dv = shifted(i)
        v0, dv0 = TABLE(i)
        assert v == pytest.approx(v0 + (resistance - 0.15) * i, rel=1e-13, abs=1e-13)
        assert dv == pytest.approx(dv0 + resistance - 0.15, rel=1e-12)
        # and so the generator's R i + brush drop with the new R, to the table's interpolation error
        assert v == pytest.approx(resistance * i + BRUSH_DROP * math.tanh(i / BRUSH_CURRENT), abs=2e-3)


def test_every_path_to_a_resistance_gives_the_same_map():
    direct = NOMINAL.replace(armature_resistance=0.2).voltage_map
    via = NOMINAL.replace(armature_resistance=0.31).replace(armature_resistance=0.2).voltage_map
    assert via == direct and via.table is TABLE  # bit for bit: shifted from the table each time
    assert NOMINAL.replace(armature_resistance=0.2).replace(armature_resistance=0.15).voltage_map is TABLE


def test_a_resistance_that_makes_va_decrease_is_refused():
    # the table's smallest slope (0.2 V/A between -5 and 5 A) is below its end slopes' mean
    table = VoltageMap.from_points([-10.0, -5.0, 5.0, 10.0], [-3.0, -1.0, 1.0, 3.0])
    assert table.min_slope() < table.resistance
    table.with_resistance(table.resistance - 0.9 * table.min_slope())  # still rising: fine
    with pytest.raises(ParameterError, match=r"\[armature_resistance\] 0.01 Ohm makes va\(x3\) decrease"):
        table.with_resistance(0.01)


@pytest.mark.parametrize("value, message", [(0.0, "must be > 0 Ohm"), (-0.1, "must be > 0 Ohm"),
                                            (math.nan, "value must be finite")])
def test_a_bad_resistance_is_one_line_naming_it(value, message):
    with pytest.raises(ParameterError, match=r"test: \[armature_resistance\] " + message) as info:
        NOMINAL.replace("test", armature_resistance=value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("value", [0.0, -1.0])
def test_a_bad_spring_scale_is_refused(value):
    with pytest.raises(ParameterError, match=r"\[spring_scale\] must be > 0 1"):
        NOMINAL.replace(spring_scale=value)


def test_a_file_resistance_far_from_the_tables_warns(tmp_path):
    text = (models_dir() / "actuator.toml").read_text()
    changed = text.replace('[armature_resistance]\nvalue = 0.15', '[armature_resistance]\nvalue = 0.2')
    assert changed != text
    (tmp_path / "actuator.toml").write_text(changed)
    (tmp_path / "va_map.csv").write_text((models_dir() / "va_map.csv").read_text())
    with pytest.warns(UserWarning, match=r"actuator.toml: \[armature_resistance\] 0.2 Ohm differs from the "
                                         r"resistance of va_map.csv \(0.15 Ohm"):
        params = load_actuator(tmp_path / "actuator.toml")
    assert params.voltage_map(10.0)[0] == pytest.approx(TABLE(10.0)[0] + 0.05 * 10.0, rel=1e-14)


@pytest.mark.parametrize("resistance", [0.15, 0.2025])
def test_the_current_that_balances_a_load_is_va_inverse_of_the_drive(resistance):
    """At rest with a load F balanced by the thrust: x3 = F / ((2 pi/h) Kt) and vbat u = va(x3) (5c).
    Started there, the plant stays there; with the table's R in place of the plant's it would not."""
    params = NOMINAL.replace(armature_resistance=resistance)
    thrust_per_ampere = 2 * math.pi / params.screw_lead * params.torque_constant
    load = 150.0  # N, below the spring contact point the only force but the thrust
    current = load / thrust_per_ampere
    va = TABLE(current)[0] + (resistance - TABLE.resistance) * current  # the closed form, not the map
    duty = va / params.battery_voltage
    assert params.voltage_map.inverse(duty * params.battery_voltage) == pytest.approx(current, rel=1e-9)
    plant = ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES)
    plant.reset(1e-3, 0.0, current)
    for _ in range(200):
        plant.advance(duty, load, 1e-3)
    x1, x2, x3 = plant.y
    assert abs(x1 - 1e-3) < 1e-9 and abs(x2) < 1e-7 and x3 == pytest.approx(current, rel=1e-7)
    wrong = ActuatorPlant(NOMINAL if resistance != 0.15 else NOMINAL.replace(armature_resistance=0.2),
                          tolerances=DEFAULT_TOLERANCES)
    wrong.reset(1e-3, 0.0, current)
    for _ in range(200):
        wrong.advance(duty, load, 1e-3)
    # another resistance: 0.05 Ohm x 2.1 A = 0.1 V off, so the current leaves the balance (towards the
    # other map's inverse; where the thrust change exceeds break-away, the position moves too)
    assert abs(wrong.y[2] - current) > 0.3


@pytest.mark.parametrize("changes", [{}, {"back_emf_constant": 0.054}, {"screw_lead": 0.0036},
                                     {"back_emf_constant": 0.0405, "armature_resistance": 0.2}])
def test_the_no_load_speed_is_vbat_u_over_the_emf_per_speed(changes):
    """No friction, no spring, no load: the thrust falls to 0, so x3 -> 0, va(0) = 0 and
    x2 -> vbat u / ((2 pi/h) Kv), whatever R (5c)."""
    frictionless = {k: 0.0 for k in ("coulomb_friction", "motor_friction_torque", "viscous_friction",
                                     "load_friction_slope")}
    params = NOMINAL.replace(**frictionless, **changes)
    plant = ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES, external_spring=True)
    plant.reset(0.0, 0.0, 0.0)
    duty = 0.05  # ~9 mm/s: 4 mm of travel in the 0.45 s, 13 time constants m_bar va'(0) / (2 pi/h)^2 Kt Kv
    for _ in range(450):
        plant.advance(duty, 0.0, 1e-3)
    speed = duty * params.battery_voltage * params.screw_lead / (2 * math.pi * params.back_emf_constant)
    assert plant.y[1] == pytest.approx(speed, rel=1e-5)
    assert abs(plant.y[2]) < 1e-4 and plant.y[0] < 5e-3


@pytest.mark.parametrize("scale", [0.9, 1.1, 2.0])
def test_spring_scale_multiplies_fs_and_keeps_the_contact_point(scale):
    nominal, scaled = SpringLoad.from_parameters(NOMINAL), SpringLoad.from_parameters(
        NOMINAL.replace(spring_scale=scale))
    assert scaled.x0 == nominal.x0
    x = np.linspace(0.0, 17e-3, 35)
    assert [scaled.force(v) for v in x] == pytest.approx([scale * nominal.force(v) for v in x], rel=1e-15)
    assert [scaled.stiffness(v) for v in x] == pytest.approx([scale * nominal.stiffness(v) for v in x],
                                                             rel=1e-13, abs=1e-9)
    plant = ActuatorPlant(NOMINAL.replace(spring_scale=scale), tolerances=DEFAULT_TOLERANCES)
    plant.reset(8e-3, 0.0, 0.0)
    assert plant.spring_force == pytest.approx(scale * nominal.force(8e-3), rel=1e-15)
