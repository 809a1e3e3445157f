"""System files with Integer, Boolean and parameter connectors for the master's tests, and the Signals
test FMU (tests/cosim_master/cfmu_signals) they use."""

from __future__ import annotations

import sys
from pathlib import Path

from cosim_systems import FOOTER, HEADER, step_hint

sys.path.insert(0, str(Path(__file__).resolve().parent / "cfmu_signals"))
from signals_spec import SIGNALS  # noqa: E402

__all__ = ["SIGNALS", "typed_connector", "element", "link", "ssd"]


def typed_connector(name: str, kind: str, type_: str = "Real", unit: str | None = None) -> str:
    unit_attribute = f' unit="{unit}"' if unit else ""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{type_}{unit_attribute}/></ssd:Connector>'


def element(name: str, fmu: Path, connectors: list[str], step: float | None = 0.01) -> str:
    body = f"<ssd:Connectors>{''.join(connectors)}</ssd:Connectors>" if connectors else ""
    return (f'<ssd:Component name="{name}" source="{Path(fmu).resolve()}">{body}{step_hint(step)}'
            "</ssd:Component>")


def link(start: str, end: str, suppress: bool = False) -> str:
    """'Element.connector' or '.connector' (the system's own) at each end, as written (start, end)."""
    se, sc = start.split(".", 1)
    ee, ec = end.split(".", 1)
    attributes = (f'{f"startElement={chr(34)}{se}{chr(34)} " if se else ""}startConnector="{sc}" '
                  f'{f"endElement={chr(34)}{ee}{chr(34)} " if ee else ""}endConnector="{ec}"')
    suppressed = ' suppressUnitConversion="true"' if suppress else ""
    return f"<ssd:Connection {attributes}{suppressed}/>"


MM = '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>'


def ssd(connectors: list[str], elements: list[str], connections: list[str], bindings: str = "",
        name: str = "Typed") -> str:
    """A one-level system (each connection on its own line, so messages' line numbers can be checked),
    with the unit mm defined."""
    own = f"<ssd:Connectors>{''.join(connectors)}</ssd:Connectors>" if connectors else ""
    links = "<ssd:Connections>\n" + "\n".join(connections) + "\n</ssd:Connections>" if connections else ""
    return (HEADER.format(name=name) + f'<ssd:System name="{name}">{own}{bindings}'
            f"<ssd:Elements>{''.join(elements)}</ssd:Elements>\n{links}</ssd:System>\n" + MM + FOOTER)
