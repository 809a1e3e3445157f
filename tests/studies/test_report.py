"""`clutch-fmu report`: the quick report through the FMUs, its files, figures, numbers and the CLI."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from clutch_fmu import cli
from clutch_fmu.studies.closed_loop import CONTROLLERS
from clutch_fmu.studies.experiment import RESULT_COLUMNS, Mismatch, Run, read_results
from clutch_fmu.studies.metrics import SegmentMetrics, scenario_metrics
from clutch_fmu.studies.report import ReportJob, Results, overshoot_bound, render, summarize, write_report
from clutch_fmu.studies.scenarios import load_scenario, scenario_names

SCENARIO = "step-0-10-11-0"
EDGES = "Edges: end stops, holding, an unmeasured battery, the robustness envelope"
EDGES_FIGURES = ("edges/impact.png", "edges/holding.png", "edges/battery-estimate.png")
PROGRESS = re.compile(r"^\[(\d+)/(\d+)\] (\S+) / (\S+)(?: / (.+))? \.\.\. \d+\.\d s$")


@pytest.fixture(scope="module")
def quick(fmu_dir, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("report")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        path = write_report(out, fmu_dir=fmu_dir, quick=True)
    return {"out": out, "path": path, "text": path.read_text(encoding="utf-8"), "stderr": err.getvalue()}


def section(text: str, heading: str) -> str:
    """The body of the `## heading` section of a markdown text."""
    start = text.index(f"## {heading}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end >= 0 else len(text)]


def row(body: str, first_cell: str) -> list[str]:
    """The cells of the table row whose first cell is `first_cell`."""
    lines = [ln for ln in body.splitlines() if ln.startswith(f"| {first_cell} |")]
    assert len(lines) == 1, f"{first_cell}: {lines}"
    return [c.strip() for c in lines[0].strip("|").split("|")]


def metrics_json(out: Path, controller: str) -> dict:
    return json.loads((out / SCENARIO / controller / "metrics.json").read_text())


def test_quick_report_has_the_scenario_both_controllers_and_the_paper_claims(quick):
    assert quick["path"] == quick["out"] / "report.md"
    text = quick["text"]
    body = section(text, SCENARIO)
    assert row(body, "`default`")[5] == "yes"  # spec column
    assert row(body, "`pid`")[5].startswith("**no**")
    # the paper's claims beside the measured rows, and checked against them
    assert row(body, "*paper's claim: PID*")[1:4] == ["> 0.300", "", "0.250"]
    assert row(body, "*paper's claim: NL*")[1:4] == ["< 0.150", "", "< 0.100"]
    claims = section(text, "The paper's claims against these runs (nominal plant)")
    assert row(claims, "NL settles < 0.15 s with steady error < 0.1 mm")[3].startswith("yes")
    assert "0.6 mm" in claims and "dithers far less" in claims
    assert row(claims, "4 rad/s sine: PID peak error, about twice the NL's")[3] == "not run"  # quick
    # quick: no other scenario, no other controller
    assert [h for h in re.findall(r"^## (\S+)$", text, re.M) if h in scenario_names()] == [SCENARIO]
    assert not any(f"| `{c}` |" in text for c in CONTROLLERS if c not in ("default", "pid"))
    robust = section(text, "Robustness: the spec under plant mismatch (paper Sec. IV)")
    assert row(robust, "mass +20%, friction -50% | `default`")[5] == "yes"
    assert "## Reading" in text and "no sensor noise" in text
    assert "[mm]" in text and "[m]" not in text and "[m/s]" not in text  # millimetres only


def test_progress_goes_to_stderr_one_line_per_run(quick):
    lines = quick["stderr"].strip().splitlines()
    matches = [PROGRESS.match(ln) for ln in lines]
    assert all(matches), lines
    assert [(int(m[1]), int(m[2])) for m in matches] == [(i, 6) for i in range(1, 7)]
    assert {(m[3], m[4], m[5]) for m in matches} == {
        (SCENARIO, "default", None),
        (SCENARIO, "pid", None),
        (SCENARIO, "default", "mass +20%, friction -50%"),
        (SCENARIO, "pid", "mass +20%, friction -50%"),
        (SCENARIO, "default", "sensor noise"),
        (SCENARIO, "pid", "sensor noise"),
    }


@pytest.mark.slow
def test_png_links_are_relative_files_and_real_pictures(quick):
    import matplotlib.image as mpimg

    links = re.findall(r"\]\(([^)]+\.png)\)", quick["text"])
    assert f"{SCENARIO}/default/figure.png" in links and f"{SCENARIO}/pid/figure.png" in links
    runs = {link for link in links if not link.startswith("edges/")}
    assert len(runs) == 4  # two nominal runs, two under the mismatch
    assert set(links) - runs == set(EDGES_FIGURES)  # report_edges.py's
    for link in set(links):
        assert not Path(link).is_absolute()
        png = quick["out"] / link
        assert png.is_file(), link
        image = mpimg.imread(png)
        height, width = image.shape[:2]
        assert height > 500 and width > 500
        # the plot area (inside the margins) holds curves, grids and labels, not a blank canvas
        area = image[int(0.05 * height) : int(0.95 * height), int(0.1 * width) : int(0.95 * width), :3]
        colours = np.unique((area.reshape(-1, 3) * 255).round().astype(int), axis=0)
        assert len(colours) > 100, f"{link}: {len(colours)} colours"
        assert np.mean(np.any(area < 0.9, axis=-1)) > 0.02  # some ink on it


@pytest.mark.parametrize("controller", ["default", "pid"])
def test_metrics_json_recomputes_from_results_csv(quick, controller):
    folder = quick["out"] / SCENARIO / controller
    data = read_results(folder / "results.csv")
    scenario = load_scenario(SCENARIO)
    assert len(data) == round(scenario.stop_time / 1e-3) + 1
    recomputed = scenario_metrics(scenario, data["time"], data["reference"], data["position"], data["u"])
    stored = metrics_json(quick["out"], controller)
    assert (stored["scenario"], stored["controller"], stored["mismatch"]) == (SCENARIO, controller, "nominal")
    assert len(stored["segments"]) == len(recomputed) == len(scenario.segments())
    for got, want in zip(stored["segments"], recomputed, strict=True):
        want = want.to_mm_dict()
        assert got.keys() == want.keys()
        for key, value in want.items():
            if value is None:
                assert got[key] is None, key
            else:
                assert got[key] == pytest.approx(value, abs=1e-9), key
    # and the report's row is the worst of these
    cells = row(section(quick["text"], SCENARIO), f"`{controller}`")
    settle = [s["settling_time_s"] for s in stored["segments"]]
    assert cells[1] == ("never" if None in settle else f"{max(settle):.3f}")
    assert cells[3] == f"{max(s['steady_state_error_mm'] for s in stored['segments']):.3f}"


def test_default_meets_the_spec_through_the_fmus_and_the_pid_is_worse(quick):
    default = metrics_json(quick["out"], "default")["segments"]
    pid = metrics_json(quick["out"], "pid")["segments"]
    assert len(default) == len(pid) == 3
    for i, (d, p) in enumerate(zip(default, pid, strict=True)):
        assert d["settling_time_s"] is not None and d["settling_time_s"] < 0.15, i
        assert d["steady_state_error_mm"] < 0.1, i
        assert d["overshoot_mm"] < 0.2, i
        slower = p["settling_time_s"] is None or p["settling_time_s"] > d["settling_time_s"]
        assert slower or p["steady_state_error_mm"] > d["steady_state_error_mm"], i


@pytest.mark.slow
def test_cli_report_writes_the_quick_report(fmu_dir, tmp_path, capsys, quick):
    assert cli.main(["report", "--quick", "--out", str(tmp_path / "r"), "--fmus", str(fmu_dir)]) == 0
    captured = capsys.readouterr()
    assert f"wrote {tmp_path / 'r' / 'report.md'}" in captured.out
    assert len([ln for ln in captured.err.splitlines() if PROGRESS.match(ln)]) == 6
    assert (tmp_path / "r" / SCENARIO / "pid" / "results.csv").is_file()
    # the command's report is the one write_report makes: the same numbers, rows and verdicts
    text = (tmp_path / "r" / "report.md").read_text(encoding="utf-8")
    assert section(text, SCENARIO) == section(quick["text"], SCENARIO)
    for controller in ("default", "pid"):
        written = (tmp_path / "r" / SCENARIO / controller / "results.csv").read_bytes()
        assert written == (quick["out"] / SCENARIO / controller / "results.csv").read_bytes(), controller


def test_cli_rejects_an_unknown_scenario_or_controller_listing_the_valid_names(fmu_dir, tmp_path, capsys):
    out = ["--out", str(tmp_path / "x"), "--fmus", str(fmu_dir)]
    assert cli.main(["run", "no-such-scenario", *out]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'no-such-scenario'" in err
    assert all(name in err for name in scenario_names())
    assert cli.main(["run", SCENARIO, "--controller", "bang-bang", *out]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'bang-bang'" in err
    assert all(c in err for c in CONTROLLERS)
    assert not (tmp_path / "x").exists()


def segment(settling: float | None, steady: float, dither: float = 1.0) -> SegmentMetrics:
    return SegmentMetrics(0.0, 0.4, 0.01, settling, 0.0, steady, dither)


def test_summary_takes_the_worst_step_and_never_beats_any_time():
    s = summarize([segment(0.1, 0.02e-3, 3.0), segment(None, 0.01e-3, 1.0), segment(0.3, 0.2e-3, 2.0)])
    assert s.settling is None and s.steady == 0.2e-3 and s.dither == 2.0
    assert s.spec_steps == 1 and not s.spec  # only the first step meets it
    s = summarize([segment(0.1, 0.02e-3), segment(0.149, 0.099e-3)])
    assert s.settling == 0.149 and s.spec_steps == 2 and s.spec
    assert not summarize([segment(0.15, 0.0)]).spec  # < 0.15 s, strictly


def test_the_reading_follows_the_numbers_not_a_script():
    """Swap the outcomes (the PID meets the spec, the default does not): the text must follow."""
    scenario = load_scenario(SCENARIO)
    data = np.zeros(3, dtype=[(c, float) for c in RESULT_COLUMNS])
    results = Results()
    for controller, seg in (("default", segment(None, 0.5e-3, 30.0)), ("pid", segment(0.05, 0.01e-3, 2.0))):
        run = Run(scenario, controller, Mismatch(), data, [seg] * 3)
        results.add(ReportJob(SCENARIO, controller, Mismatch(), f"{SCENARIO}/{controller}"), run)
    text = render(results, quick=True, elapsed=0.0, count=2)
    assert row(section(text, SCENARIO), "`pid`")[5] == "yes"
    assert "holds for `pid`; it fails for `default`" in text
    claims = section(text, "The paper's claims against these runs (nominal plant)")
    assert row(claims, "NL settles < 0.15 s with steady error < 0.1 mm")[3].startswith("no")
    assert row(claims, "PID settling time")[3] == "no"
    assert row(claims, "NL's control signal dithers far less than the PID's")[3].startswith("no")


@pytest.mark.parametrize(("default_mm", "filtered_mm", "verdict"), [
    (0.02, 0.03, "`default` and `filtered` within it"),
    (0.02, 0.49, "`default` within it; `filtered` above it"),   # issue 19: `filtered` before its tuning
    (0.30, 0.03, "`filtered` within it; `default` above it"),
])
def test_the_overshoot_reading_follows_the_numbers(default_mm, filtered_mm, verdict):
    """The observer paragraph names which design keeps the overshoot bound of paper-spec.toml."""
    scenario = load_scenario(SCENARIO)
    data = np.zeros(3, dtype=[(c, float) for c in RESULT_COLUMNS])
    results = Results()
    for controller, over in (("default", default_mm), ("filtered", filtered_mm)):
        seg = dataclasses.replace(segment(0.1, 0.01e-3), overshoot=over * 1e-3)
        results.add(ReportJob(SCENARIO, controller, Mismatch(), f"{SCENARIO}/{controller}"),
                    Run(scenario, controller, Mismatch(), data, [seg] * 3))
    reading = section(render(results, quick=True, elapsed=0.0, count=2), "Reading")
    assert f"against the overshoot bound of {overshoot_bound() * 1e3:.3f} mm" in reading
    assert f"overshoots at most {default_mm:.3f} mm" in reading
    assert f") {filtered_mm:.3f} mm, against" in reading
    assert f"paper-spec.toml`): {verdict};" in reading


def test_dither_with_sensor_noise_is_measured_not_quoted(quick):
    """The report's dither reading uses its own noisy runs (figures in sensor-noise/)."""
    text = quick["text"]
    match = re.search(
        r"with it, on step-0-10-11-0, the median dither is `default` ([\d.]+) /s, `pid` ([\d.]+) /s", text
    )
    assert match, "the noisy dither numbers are missing"
    assert float(match[1]) > 0.0 and float(match[2]) > 0.0
    assert (quick["out"] / "sensor-noise" / "step-0-10-11-0" / "pid" / "figure.png").is_file()


def test_quick_report_has_the_edges_section_with_its_figures(quick, params):
    """Issue 19 item 7: the Edges section after the robustness table, its figures real PNGs beside
    report.md, its impact rows the runs of `report_edges.impact_run` (mm/s, N, um as shown), its holding
    travel below 1 um, its battery table 5 voltages x measured/estimated, the quick envelope's fractions."""
    import matplotlib.image as mpimg

    from clutch_fmu.studies.report_edges import BATTERY_VOLTAGES, QUICK_SAMPLES, impact_run

    text = quick["text"]
    body = section(text, EDGES)
    assert text.index("## Robustness") < text.index("## Edges") < text.index("## Reading")
    for link in EDGES_FIGURES:
        assert f"]({link})" in body
        image = mpimg.imread(quick["out"] / link)
        assert image.shape[0] > 300 and image.shape[1] > 500
        assert np.mean(np.any(image[..., :3] < 0.9, axis=-1)) > 0.02  # some ink on it
    for side, e in ((1, 0.0), (-1, 0.5)):
        run = impact_run(params, side, e)
        cells = [ln for ln in body.splitlines() if ln.startswith(f"| {side:+d} | {e:g} |")]
        assert len(cells) == 1
        cells = [c.strip() for c in cells[0].strip("|").split("|")]
        assert cells[3] == f"{run.impact_speed * 1e3:.1f}" and cells[7] == f"{run.resting_force:.0f}"
        assert cells[8] in ("0.000", "-0.000")  # final - stop, um
    travel = re.findall(r"^\| (?:release|at rest)[^|]*\| `\w+` \| [\d.]+ \| ([\d.]+) \|$", body, re.M)
    assert len(travel) == 6 and all(float(t) < 1.0 for t in travel)
    battery = re.findall(r"^\| (\d+) \| (measured|estimated) \|", body, re.M)
    assert battery == [(f"{v:g}", m) for v in BATTERY_VOLTAGES for m in ("measured", "estimated")]
    assert f"0 corners + {QUICK_SAMPLES} samples (seed 2019)" in body
    assert re.search(r"^  settling +< 1\.20 T_min .* (PASS|FAIL)$", body, re.M)


@pytest.mark.slow
def test_full_report_contains_every_scenario_and_controller(fmu_dir, tmp_path):
    """The real thing once (about 25 s): every scenario file gets a section with every controller."""
    with contextlib.redirect_stderr(io.StringIO()):
        text = write_report(tmp_path / "full", fmu_dir=fmu_dir).read_text(encoding="utf-8")
    for name in scenario_names():
        body = section(text, name)
        for controller in CONTROLLERS:
            assert f"| `{controller}` |" in body, (name, controller)
    assert "## Reading" in text
    for label in (
        "mass +20%, friction -50%",
        "vbat 10 V (measured)",
        "vbat 10 V (unknown)",
        "vbat 14 V (measured)",
    ):
        assert label in text
    assert "128 corners + 200 samples (seed 2019)" in section(text, EDGES)
    links = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert len(links) >= 5 * len(scenario_names()) and all(
        (tmp_path / "full" / link).is_file() for link in links
    )
