"""Waivers: known failures of the conformance check, accepted in writing and within a bound.

A waiver file (TOML) lists failures of parts an FMU's author cannot fix (a third-party export
library, say). Each waived finding is still printed, as WAIVED with the reason; a finding a waiver
does not cover stays FAILED. ::

    [[waiver]]
    rule = "no-leak"                      # the rule whose failure it accepts
    generation_tool = "pythonfmu 0.7.0"   # only FMUs whose generationTool contains this text
    reason = "..."                        # printed with every finding it waives
    [waiver.limits]                       # a measuring rule: the raised limits; past them it fails
    resident_kib_per_instance = 8

A rule that measures (`MEASURED_LIMITS`) is waived only up to the waiver's limits (the rule's own for
the quantities it does not name): a leak that grows past the known one still fails.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import CosimError
from ..fmi.description import description_root
from .findings import Finding
from .probes import LEAK_LIMITS, leak_verdict

# rule -> (its limits by quantity, the verdict on values against limits)
MEASURED_LIMITS = {"no-leak": (LEAK_LIMITS, leak_verdict)}
KEYS = {"rule", "generation_tool", "reason", "limits"}


class WaiverError(CosimError):
    """A waiver file that cannot be used: the message names the file, the waiver and the reason."""


@dataclass(frozen=True)
class Waiver:
    origin: str  # "FILE: waiver N"
    rule: str
    generation_tool: str
    reason: str
    limits: tuple[tuple[str, float], ...] = ()

    def applies_to(self, finding: Finding, generation_tool: str) -> bool:
        return not finding.passed and finding.rule == self.rule and self.generation_tool in generation_tool


def load_waivers(path: str | Path) -> list[Waiver]:
    """The waivers of a file, each checked (known keys, rule, limit names and numbers)."""
    from .findings import RULES

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WaiverError(f"{path}: waiver file not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise WaiverError(f"{path}: cannot read: {exc}") from None
    entries = data.get("waiver", [])
    if set(data) - {"waiver"} or not isinstance(entries, list):
        raise WaiverError(f"{path}: expected only [[waiver]] tables")
    waivers = []
    for number, entry in enumerate(entries, start=1):
        origin = f"{path}: waiver {number}"
        unknown = set(entry) - KEYS
        if unknown:
            raise WaiverError(f"{origin}: unknown key {', '.join(sorted(unknown))}")
        for key in ("rule", "generation_tool", "reason"):
            if not isinstance(entry.get(key), str) or not entry[key].strip():
                raise WaiverError(f"{origin}: `{key}` must be a non-empty string")
        rule = entry["rule"]
        if rule not in RULES:
            raise WaiverError(f"{origin}: unknown rule {rule!r}")
        limits = entry.get("limits", {})
        own = MEASURED_LIMITS.get(rule, ({}, None))[0]
        if not isinstance(limits, dict) or (limits and not own):
            measuring = ", ".join(MEASURED_LIMITS)
            raise WaiverError(f"{origin}: [limits] is only for a rule that measures ({measuring})")
        for name, value in limits.items():
            if name not in own:
                raise WaiverError(f"{origin}: limits.{name}: not a quantity of {rule} ({', '.join(own)})")
            if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                raise WaiverError(f"{origin}: limits.{name}: must be a number >= 0, got {value!r}")
        waivers.append(
            Waiver(origin, rule, entry["generation_tool"], entry["reason"],
                   tuple((k, float(v)) for k, v in limits.items()))
        )
    return waivers


def generation_tool(fmu: Path) -> str:
    """The FMU's generationTool attribute ("" if the description cannot be read: nothing matches)."""
    try:
        root = description_root(fmu)
    except (CosimError, OSError):
        return ""
    return root.get("generationTool", "")


def apply_waivers(findings: list[Finding], waivers: list[Waiver]) -> list[Finding]:
    """The findings with each failure a waiver covers marked waived (passed); a failure a waiver names
    but does not cover (a measured value past its limits) keeps failing and says so."""
    if not waivers:
        return findings
    tools: dict[Path, str] = {}
    result = []
    for f in findings:
        if not f.passed:
            tool = tools.setdefault(f.fmu, generation_tool(f.fmu))
            waiver = next((w for w in waivers if w.applies_to(f, tool)), None)
            if waiver is not None:
                f = _waive(f, waiver)
        result.append(f)
    return result


def _waive(f: Finding, waiver: Waiver) -> Finding:
    if f.rule not in MEASURED_LIMITS:
        return replace(f, passed=True, waiver=f"{waiver.reason} [{waiver.origin}]")
    own, verdict = MEASURED_LIMITS[f.rule]
    values = dict(f.values)
    if set(values) != set(own):  # the rule did not measure (it failed before): nothing to bound
        return replace(f, message=f"{f.message} ({waiver.origin} needs measured values: not waived)")
    passed, message = verdict(values, {**own, **dict(waiver.limits)})
    if not passed:
        return replace(f, message=f"{message} (beyond the limits of {waiver.origin})")
    prefix = f.message.split(": ", 1)[0] + ": " if ": " in f.message else ""
    return replace(f, message=prefix + message, passed=True, waiver=f"{waiver.reason} [{waiver.origin}]")
