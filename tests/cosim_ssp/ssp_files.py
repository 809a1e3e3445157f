"""Small system files of either SSP version for the SSP reader's tests, and the values an instance holds
after initialization (read back from the FMU itself)."""

from __future__ import annotations

from pathlib import Path

from cosim.master.observers import Observer
from cosim.master.system import System

NAMESPACES = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
    'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"'
)


def ssd(body: str, version: str = "1.0", name: str = "sys", after: str = "") -> str:
    """A system file: `body` is the root system's content (Connectors, ParameterBindings, Elements, ...);
    `after` what follows the system (Units, DefaultExperiment, Annotations)."""
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription name="{name}" '
        f'version="{version}" {NAMESPACES}>\n<ssd:System name="{name}">\n{body}\n</ssd:System>\n{after}'
        "</ssd:SystemStructureDescription>\n"
    )


def parameters(values: dict[str, tuple[str, str]], version: str = "1.0", inline: bool = True) -> str:
    """An ssv:ParameterSet: name -> (type, value text) or (type, value text, unit)."""
    items = "".join(
        f'<ssv:Parameter name="{k}"><ssv:{v[0]} value="{v[1]}"'
        + (f' unit="{v[2]}"' if len(v) > 2 else "")
        + "/></ssv:Parameter>"
        for k, v in values.items()
    )
    head = "" if inline else '<?xml version="1.0" encoding="UTF-8"?>\n'
    namespaces = NAMESPACES if not inline else ""
    return (f'{head}<ssv:ParameterSet version="{version}" name="values" {namespaces}>'
            f"<ssv:Parameters>{items}</ssv:Parameters></ssv:ParameterSet>")


def mapping(entries: str, version: str = "1.0", inline: bool = True) -> str:
    head = "" if inline else '<?xml version="1.0" encoding="UTF-8"?>\n'
    namespaces = NAMESPACES if not inline else ""
    return f'{head}<ssm:ParameterMapping version="{version}" {namespaces}>{entries}</ssm:ParameterMapping>'


def binding(values: str = "", mapping_text: str = "", source: str = "", mapping_source: str = "",
            prefix: str = "") -> str:
    """One ssd:ParameterBinding in ssd:ParameterBindings."""
    attributes = (f' source="{source}"' if source else "") + (f' prefix="{prefix}"' if prefix else "")
    inner = f"<ssd:ParameterValues>{values}</ssd:ParameterValues>" if values else ""
    if mapping_text or mapping_source:
        m = f' source="{mapping_source}"' if mapping_source else ""
        inner += f"<ssd:ParameterMapping{m}>{mapping_text}</ssd:ParameterMapping>"
    return f"<ssd:ParameterBindings><ssd:ParameterBinding{attributes}>{inner}</ssd:ParameterBinding>" \
           "</ssd:ParameterBindings>"


def pid_component(fmu: Path, inner: str = "", name: str = "PID", source: str | None = None) -> str:
    """The C PID as a component (no connections: its inputs keep their start values)."""
    return (f'<ssd:Component name="{name}" source="{source or Path(fmu).resolve()}">{inner}'
            '<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            '<osp:StepSizeHint value="0.001"/></ssc:Annotation></ssd:Annotations></ssd:Component>')


def elements(*items: str) -> str:
    return f"<ssd:Elements>{''.join(items)}</ssd:Elements>"


class Snapshot(Observer):
    """The named variables of each component, read from the FMU right after initialization."""

    def __init__(self, wanted: dict[str, list[str]]):
        self.wanted, self.values = wanted, {}

    def simulation_initialized(self, master) -> None:
        for runtime in master.order:
            slave = runtime.instance.slave
            for name in self.wanted.get(runtime.name, []):
                var = runtime.plan.model.variables[name]
                get = {"Real": slave.getReal, "Integer": slave.getInteger, "Boolean": slave.getBoolean,
                       "Enumeration": slave.getInteger}[var.type]
                self.values[f"{runtime.name}.{name}"] = get([var.value_reference])[0]


def initialized_values(path: Path, wanted: dict[str, list[str]]) -> dict[str, object]:
    """Load and run `path` for one step; `Component.variable` -> its value after initialization."""
    snapshot = Snapshot(wanted)
    with System.load(path) as system:
        system.run(stop_time=0.001, observers=[snapshot])
    return snapshot.values


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
