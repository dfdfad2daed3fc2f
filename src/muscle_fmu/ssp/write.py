"""SSP writing, in one place for every system the project writes (the closed loop and the plan
in control/systems.py, the actuator in bodies/actuator.py): an SSD's components with their
connectors and parameter bindings, the connections, OMSimulator's annotation with the
communication step and a DefaultExperiment; and the bindings an SSD states, read back."""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

from muscle_fmu.fmu.model_description import base_unit_attrs

NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"')


def connector(name: str, kind: str, unit: str) -> str:
    return f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:Real unit="{unit}"/></ssd:Connector>'


def component(name: str, connectors: list[tuple[str, str, str]], bindings: dict[str, float] | None) -> str:
    """An SSD component from resources/{name}.fmu: its connectors (name, kind, unit) and its
    parameter bindings."""
    text = [f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{name}.fmu">', "        <ssd:Connectors>",
            *(connector(*c) for c in connectors), "        </ssd:Connectors>"]
    if bindings:
        params = "\n".join(f'                  <ssv:Parameter name={quoteattr(n)}><ssv:Real value="{v!r}"/>'
                           "</ssv:Parameter>" for n, v in bindings.items())
        text += ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
                 "            <ssd:ParameterValues>", f'              <ssv:ParameterSet version="1.0" name="{name}">',
                 "                <ssv:Parameters>", params, "                </ssv:Parameters>",
                 "              </ssv:ParameterSet>", "            </ssd:ParameterValues>",
                 "          </ssd:ParameterBinding>", "        </ssd:ParameterBindings>"]
    return "\n".join(text + ["      </ssd:Component>"])


def system_text(name: str, description: str, components: list[str], connections: list[tuple[str, str, str, str]],
                step: float, stop: float, units=("N", "V", "mol/L")) -> str:
    """An SSD: the components, the connections (start element, connector, end element,
    connector), OMSimulator's annotation with the communication step and a DefaultExperiment."""
    links = "\n".join(f'      <ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" '
                      f'endConnector="{d}"/>' for a, b, c, d in connections)
    unit_defs = "\n".join(f'    <ssc:Unit name="{u}"><ssc:BaseUnit {base_unit_attrs(u)}/></ssc:Unit>' for u in units)
    elements = "\n".join(components)
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {NS} name="{name}" version="1.0">
  <ssd:System name="{name}" description="{description}">
    <ssd:Elements>
{elements}
    </ssd:Elements>
    <ssd:Connections>
{links}
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation>
            <oms:FixedStepMaster description="oms-ma" stepSize="{step!r}" absoluteTolerance="0.0001" relativeTolerance="0.0001"/>
          </oms:SimulationInformation>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
  <ssd:Units>
{unit_defs}
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}"/>
</ssd:SystemStructureDescription>
'''


def bindings_of(ssp: Path) -> dict[str, float]:
    """The muscle's parameter bindings as the SSD states them ({'muscle.frequency': 50, ...})."""
    from fmpy.ssp.ssd import read_ssd
    ssd = read_ssd(str(ssp))
    out = {}
    for element in ssd.system.elements:
        for binding in element.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    out[f"{element.name}.{p.name}"] = float(p.value)
    return out
