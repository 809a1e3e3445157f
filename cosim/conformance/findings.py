"""A conformance verdict (`Finding`), the list of every rule the checker applies, and how findings count.

A finding is passed, failed (with the severity it counts with: the rule's, `cosim.conformance.rules`,
or a lower one of its own), waived (a known failure accepted by a waiver: then `passed`) or not run
(`not_run`: the rule could not run, for instance because fmi2Instantiate failed; its reason in
`message`; counted apart, neither passed nor failed).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .dynamic import DYNAMIC_RULES
from .rules import ERROR, WARNING, severity
from .rules import RULES as RULE_TABLE
from .static import STATIC_RULES

RULES = (*STATIC_RULES, *DYNAMIC_RULES)


@dataclass(frozen=True)
class Finding:
    """One rule's verdict on one element of one FMU. `values`: what a measuring rule measured (by
    quantity); `waiver`: the reason a known failure is accepted (then `passed` is True); `severity`:
    a failed finding's own severity when lower than its rule's ("" = the rule's); `not_run`: the rule
    could not run (`message` says why)."""

    fmu: Path
    element: str
    rule: str
    message: str
    passed: bool
    values: tuple[tuple[str, float], ...] = ()
    waiver: str = ""
    severity: str = ""
    not_run: bool = False

    @property
    def failed(self) -> bool:
        return not self.passed and not self.not_run

    def counts_as(self, profile: str = "fmi") -> str:
        """"ok", "waived", "not run", or the severity of a failure under `profile`."""
        if self.waiver:
            return "waived"
        if self.passed:
            return "ok"
        if self.not_run:
            return "not run"
        return severity(self.rule, profile, self.severity) if self.rule in RULE_TABLE else ERROR

    def line(self, profile: str = "fmi") -> str:
        verdict = self.counts_as(profile)
        verdict = {"waived": "WAIVED", "ok": "ok", "not run": "NOT RUN"}.get(verdict, verdict.upper())
        message = " ".join(self.message.split())
        if self.waiver:
            message += f" (waived: {' '.join(self.waiver.split())})"
        return f"{self.fmu}: {self.element}: {self.rule}: {verdict}" + (f": {message}" if message else "")


def failures(findings: Iterable[Finding]) -> list[Finding]:
    """The failed findings, whatever their severity (not the waived, not the not run)."""
    return [f for f in findings if f.failed]


def counted(findings: Iterable[Finding], profile: str = "fmi", strict: bool = False) -> list[Finding]:
    """The findings that make a check fail: errors under `profile`, and warnings too when `strict`."""
    levels = {ERROR, WARNING} if strict else {ERROR}
    return [f for f in findings if f.failed and f.counts_as(profile) in levels]


def errors(findings: Iterable[Finding], profile: str = "fmi") -> list[Finding]:
    """The failed findings that count as errors under `profile`."""
    return counted(findings, profile)
