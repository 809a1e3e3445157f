"""The conformance corpus (tests/conformance_corpus/cases.py) through the checker and through fmpy.

The checker: every well-made FMU gets no error under the default profile (issue 16: no false failures),
each defect FMU exactly the failed findings its case lists (its own error or warning, plus the info its
model's habits give). fmpy.simulate_fmu: each well-made FMU computes what its closed form says, so the
corpus is made of working FMUs, not of descriptions only.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conformance_corpus.cases import CASES, DEFECTS, GOOD
from fmpy import simulate_fmu

from cosim.conformance.check import check_fmus
from cosim.conformance.findings import errors, failures
from cosim.conformance.rules import RULES

# What the checker of this branch gets wrong, by case: these expectations fail until the checker is
# fixed; strict, so each one turns red the day the checker passes it, to be removed here.
PENDING: dict[str, str] = {}


def cases(names: list[str]) -> list:
    """The case names as parameters, those of PENDING marked as strict expected failures."""
    return [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=PENDING[n])) if n in PENDING else n
            for n in names]


@pytest.fixture(scope="module")
def checked(conformance_corpus) -> dict[str, list]:
    """Case name -> its findings: the whole corpus checked once, two FMUs at a time."""
    paths = conformance_corpus.all()
    findings = check_fmus(list(paths.values()), jobs=2)
    return {name: [f for f in findings if f.fmu == path] for name, path in paths.items()}


def verdicts(findings) -> dict[str, str]:
    """rule -> the severities its failed findings count with (default profile), joined by '/'."""
    seen: dict[str, set[str]] = {}
    for f in failures(findings):
        seen.setdefault(f.rule, set()).add(f.counts_as())
    return {rule: "/".join(sorted(levels)) for rule, levels in seen.items()}


def report(findings) -> str:
    return "\n".join(f.line() for f in failures(findings))


# -- the checker ------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", cases([c.name for c in GOOD]))
def test_well_made_fmus_get_no_error(checked, name):
    assert errors(checked[name]) == [], report(checked[name])
    # and every rule ran on them: none was left out or not run
    assert {f.rule for f in checked[name]} == {rule for rule, r in RULES.items() if r.kind != "option"}
    assert [f.line() for f in checked[name] if f.not_run] == []


@pytest.mark.slow
@pytest.mark.parametrize("name", cases([c.name for c in GOOD]))
def test_well_made_fmus_get_only_the_warnings_and_info_of_their_habits(checked, name):
    assert verdicts(checked[name]) == CASES[name].expected, report(checked[name])


@pytest.mark.slow
@pytest.mark.parametrize("name", cases([c.name for c in DEFECTS]))
def test_each_defect_fmu_gets_exactly_its_findings(checked, name):
    findings = checked[name]
    expected = CASES[name].expected
    wanted = {rule for rule, level in expected.items() if level == "error"}
    assert {f.rule for f in errors(findings)} == wanted, report(findings)
    assert verdicts(findings) == expected, report(findings)


def test_every_rule_a_c_fmu_can_show_has_a_defect_fmu():
    shown = {rule for case in CASES.values() for rule in case.expected}
    assert shown >= {rule for rule, r in RULES.items() if r.kind != "option"}
    assert set(shown) <= set(RULES)  # and the table names only rules the checker has


def test_the_expected_severities_are_the_rules_own_or_lower():
    order = ("info", "warning", "error")
    for name, case in CASES.items():
        for rule, level in case.expected.items():
            assert order.index(level) <= order.index(RULES[rule].severity), (name, rule)


# -- the FMUs work: fmpy runs each well-made one against its closed form ------------------------------
def run(fmu: Path, stop: float, step: float, output: list[str], **options) -> np.ndarray:
    return simulate_fmu(str(fmu), stop_time=stop, output_interval=step, output=output, **options)


def ball_height(t: float, h0: float = 1.0, g: float = 9.81, e: float = 0.7, v_min: float = 0.1) -> float:
    """The bouncing ball's height at t (s): parabolic flights between impacts, at rest below v_min."""
    start, v = math.sqrt(2.0 * h0 / g), 0.0
    if t <= start:
        return h0 - 0.5 * g * t * t
    v = e * g * start  # upwards after the first impact
    while v >= v_min:
        flight = 2.0 * v / g
        if t <= start + flight:
            s = t - start
            return v * s - 0.5 * g * s * s
        start, v = start + flight, e * v
    return 0.0


@pytest.mark.parametrize("step", [0.01, 0.25])  # 0.25 s: several impacts fall inside one step
def test_bouncing_ball_bounces_as_its_closed_form(conformance_corpus, step):
    result = run(conformance_corpus["BouncingBall"], 3.0, step, ["h", "v"])
    expected = [ball_height(t) for t in result["time"]]
    assert np.allclose(result["h"], expected, rtol=0, atol=1e-9)
    assert result["h"][-1] == 0.0 and result["v"][-1] == 0.0  # at rest before 3 s
    assert np.all(result["h"] >= -1e-12)


@pytest.mark.parametrize("k", [1.0, 2.5])
def test_dahlquist_decays_as_exp_minus_k_t(conformance_corpus, k):
    result = run(conformance_corpus["Dahlquist"], 10.0, 0.1, ["x"], start_values={"k": k})
    assert np.allclose(result["x"], np.exp(-k * result["time"]), rtol=1e-12, atol=0)


@pytest.mark.parametrize("step", [0.2, 0.7, 2.5])  # 2.5 s: two or three time events inside each step
def test_stair_counts_the_seconds(conformance_corpus, step):
    result = run(conformance_corpus["Stair"], 10.0, step, ["counter"])
    assert list(result["counter"]) == [1 + math.floor(t + 1e-9) for t in result["time"]]


def test_van_der_pol_without_damping_is_a_harmonic_oscillator(conformance_corpus):
    result = run(conformance_corpus["VanDerPol"], 20.0, 0.01, ["x0", "x1"], start_values={"mu": 0.0})
    t = result["time"]
    assert np.allclose(result["x0"], 2.0 * np.cos(t), atol=1e-9)
    assert np.allclose(result["x1"], -2.0 * np.sin(t), atol=1e-9)


def test_van_der_pol_settles_on_its_limit_cycle(conformance_corpus):
    result = run(conformance_corpus["VanDerPol"], 20.0, 0.01, ["x0"])
    late = result["x0"][result["time"] > 10.0]
    assert 1.99 < late.max() < 2.03 and -2.03 < late.min() < -1.99  # amplitude ~2.01 for mu = 1


def test_feedthrough_feeds_every_type_through(conformance_corpus):
    starts = {"Float64_fixed_parameter": 0.5, "Float64_continuous_input": 1.25,
              "Float64_discrete_input": -3.0, "Int32_input": 7, "Boolean_input": True, "Enumeration_input": 2}
    outputs = ["Float64_continuous_output", "Float64_discrete_output", "Int32_output", "Boolean_output",
               "Enumeration_output"]
    result = run(conformance_corpus["Feedthrough"], 2.0, 0.1, outputs, start_values=starts)
    assert np.all(result["Float64_continuous_output"] == 1.75)
    assert np.all(result["Float64_discrete_output"] == -3.0)
    assert np.all(result["Int32_output"] == 7)
    assert np.all(result["Boolean_output"])
    assert np.all(result["Enumeration_output"] == 2)


def test_feedthrough_follows_an_input_signal(conformance_corpus):
    """fmpy sets the input at each communication point; the output after the step is that input (held
    over the step) plus the fixed parameter."""
    signal = np.array([(0.0, 1.0), (1.0, 4.0)], dtype=[("time", float), ("Float64_continuous_input", float)])
    result = run(conformance_corpus["Feedthrough"], 2.0, 0.1, ["Float64_continuous_output"],
                 start_values={"Float64_fixed_parameter": 0.5}, input=signal)
    held = np.maximum(result["time"] - 0.1, 0.0)  # the communication point the step started from
    u = np.interp(held, signal["time"], signal["Float64_continuous_input"])
    assert np.allclose(result["Float64_continuous_output"], u + 0.5, atol=1e-12)


def test_first_order_lag_and_its_aliases(conformance_corpus):
    names = ["y", "lag.y", "u", "lag.u", "k", "lag.k", "lag.gain"]
    result = run(conformance_corpus["FirstOrderLag"], 1.0, 0.002, names, start_values={"k": 3.0, "u": 0.5})
    assert np.allclose(result["y"], 1.5 * (1.0 - np.exp(-result["time"] / 0.5)), rtol=0, atol=1e-12)
    for a, b in (("y", "lag.y"), ("u", "lag.u"), ("k", "lag.k"), ("k", "lag.gain")):
        assert np.array_equal(result[a], result[b])  # one value reference, one value
    assert np.all(result["lag.gain"] == 3.0)


def test_mass_spring_oscillates_about_its_rest_position(conformance_corpus):
    names = ["s", "v", "mass.s", "der(mass.s)", "mass.v", "mass.a"]
    result = run(conformance_corpus["MassSpring"], 1.0, 0.01, names, start_values={"f": 5.0})
    t, w, rest = result["time"], 10.0, 0.05  # w = sqrt(c / m) = sqrt(100 / 1), rest = f / c
    assert np.allclose(result["s"], rest + (0.1 - rest) * np.cos(w * t), atol=1e-12)
    assert np.allclose(result["v"], -(0.1 - rest) * w * np.sin(w * t), atol=1e-12)
    assert np.array_equal(result["s"], result["mass.s"])
    assert np.array_equal(result["v"], result["der(mass.s)"])
    assert np.array_equal(result["v"], result["mass.v"])
    assert np.allclose(result["mass.a"], (5.0 - 100.0 * result["s"]) / 1.0, atol=1e-12)


@pytest.mark.parametrize("step", [0.01, 0.05])
def test_discrete_integrator_integrates_its_input(conformance_corpus, step):
    result = run(conformance_corpus["DiscreteIntegrator"], 10.0, step, ["Out1"], start_values={"In1": 2.0})
    assert np.allclose(result["Out1"], 0.5 * 2.0 * result["time"], rtol=1e-12, atol=1e-12)


def test_discrete_integrator_refuses_a_step_off_its_sample_time(conformance_corpus):
    with pytest.raises(Exception, match="fmi2DoStep"):
        run(conformance_corpus["DiscreteIntegrator"], 1.0, 0.015, ["Out1"])


def test_the_once_per_process_integrator_refuses_a_second_instance_at_a_time(conformance_corpus, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = conformance_corpus["DiscreteIntegratorOnce"]
    md, folder = read_model_description(str(fmu)), extract(str(fmu), unzipdir=str(tmp_path / "fmu"))
    slaves = [FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="DiscreteIntegrator",
                        instanceName=f"i{k}") for k in range(2)]
    slaves[0].instantiate()
    with pytest.raises(Exception, match="Failed to instantiate"):  # fmi2Instantiate returned NULL
        slaves[1].instantiate()
    slaves[0].freeInstance()
    slaves[1].instantiate()  # one at a time: after the free, another may come
    slaves[1].freeInstance()


@pytest.mark.slow
def test_under_the_project_profile_a_real_without_unit_is_an_error(checked):
    """The unitless Reals of the Reference FMUs are info by the standard and errors by our own policy."""
    assert errors(checked["Dahlquist"]) == []
    assert {f.rule for f in errors(checked["Dahlquist"], "project")} == {"real-unit-declared"}


@pytest.mark.slow
def test_the_command_passes_the_well_made_corpus_as_ci_runs_it(conformance_corpus):
    """`python -m cosim.conformance.check --format json`: exit 0 on the well-made FMUs (the default
    profile), 1 with --strict (the FMUs with a warning) and 1 with --profile project (Reals without
    units)."""
    paths = [str(conformance_corpus[c.name]) for c in GOOD]

    def check(*options: str) -> tuple[int, dict[str, str]]:
        command = [sys.executable, "-m", "cosim.conformance.check", "--format", "json", "--jobs", "2"]
        done = subprocess.run([*command, *options, *paths], capture_output=True, text=True, timeout=600)
        report = json.loads(done.stdout)
        return done.returncode, {Path(f["fmu"]).stem: f["result"] for f in report["fmus"]}

    status, results = check()
    assert status == 0 and set(results.values()) == {"pass"}, results
    status, results = check("--strict")
    warned = {c.name for c in GOOD if "warning" in c.expected.values()}  # Feedthrough, DahlquistLatin1
    assert status == 1 and {n for n, r in results.items() if r != "pass"} == warned, results
    status, results = check("--profile", "project")
    assert status == 1 and "pass" not in results.values(), results
