"""A conformance verdict (`Finding`) and the list of every rule the checker applies."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .dynamic import DYNAMIC_RULES
from .static import STATIC_RULES

RULES = (*STATIC_RULES, *DYNAMIC_RULES)


@dataclass(frozen=True)
class Finding:
    """One rule's verdict on one element of one FMU. `values`: what a measuring rule measured (by
    quantity); `waiver`: the reason a known failure is accepted (then `passed` is True)."""

    fmu: Path
    element: str
    rule: str
    message: str
    passed: bool
    values: tuple[tuple[str, float], ...] = ()
    waiver: str = ""

    def line(self) -> str:
        verdict = "WAIVED" if self.waiver else "ok" if self.passed else "FAILED"
        message = " ".join(self.message.split())
        if self.waiver:
            message += f" (waived: {' '.join(self.waiver.split())})"
        return f"{self.fmu}: {self.element}: {self.rule}: {verdict}" + (f": {message}" if message else "")


def failures(findings: Iterable[Finding]) -> list[Finding]:
    return [f for f in findings if not f.passed]
