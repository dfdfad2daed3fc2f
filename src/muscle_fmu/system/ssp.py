"""build/controller.fmu (pythonfmu) and build/closed_loop.ssp: the muscle and the
controller as one system.

The SSP holds both FMUs in resources/ as components `muscle` and `controller`, the
connections controller.amplitude -> muscle.amplitude and muscle.f -> controller.f_measured,
the muscle's parameter bindings (pulses at 50 Hz for the whole run, amplitude 0 before
the controller speaks; a fit's SSV can replace or extend them), a DefaultExperiment of
0 to 1.5 s and OMSimulator's annotation with the 1e-3 s communication step (other tools
ignore foreign annotations; OMSimulator will not import the system without it).
"""
from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from muscle_fmu import files as io
from muscle_fmu.fmu.model_description import base_unit_attrs
from muscle_fmu.model.equations import ModelError
from muscle_fmu.system.closed_loop import MUSCLE_BINDINGS, STEP, STOP

CONTROLLER_SOURCE = Path(__file__).with_name("controller_fmu.py")
MUSCLE_PY_SOURCE = Path(__file__).with_name("muscle_py_fmu.py")
NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"')


def build_python_fmu(source: Path, out: Path) -> Path:
    """pythonfmu builds an FMU from a script; written whole or not at all, and not again
    while the script, the variable table its modelDescription is made from and pythonfmu are
    the same (pythonfmu gives every build a new GUID and date, so a rebuild would change the
    file for nothing)."""
    import pythonfmu
    from pythonfmu.builder import FmuBuilder
    from muscle_fmu.model import variables
    key = hashlib.sha256(source.read_bytes() + Path(variables.__file__).read_bytes()
                         + pythonfmu.__version__.encode()).hexdigest()
    stamp = out.parent / "gen" / f"{out.stem}.key"
    if out.is_file() and stamp.is_file() and stamp.read_text() == key:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        built = FmuBuilder.build_FMU(source, dest=tmp)
        io.write_bytes(out, io.normalised_zip(built))
    stamp.parent.mkdir(parents=True, exist_ok=True)
    io.write_text(stamp, key)
    return out


def build_controller(out: Path) -> Path:
    """build/controller.fmu from controller_fmu.py."""
    return build_python_fmu(CONTROLLER_SOURCE, out)


def _connector(name: str, kind: str, unit: str) -> str:
    return f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:Real unit="{unit}"/></ssd:Connector>'


def ssd_text(bindings: dict[str, float]) -> str:
    params = "\n".join(f'                  <ssv:Parameter name={quoteattr(n)}><ssv:Real value="{v!r}"/>'
                       "</ssv:Parameter>" for n, v in bindings.items())
    units = "\n".join(f'    <ssc:Unit name="{u}"><ssc:BaseUnit {base_unit_attrs(u)}/></ssc:Unit>' for u in ("N", "V", "mol/L"))
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {NS} name="closed_loop" version="1.0">
  <ssd:System name="closed_loop" description="muscle under PI force control of its pulse amplitude">
    <ssd:Elements>
      <ssd:Component name="muscle" type="application/x-fmu-sharedlibrary" source="resources/muscle.fmu">
        <ssd:Connectors>
{_connector("amplitude", "input", "V")}
{_connector("f", "output", "N")}
{_connector("Ca", "output", "mol/L")}
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="muscle">
                <ssv:Parameters>
{params}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/controller.fmu">
        <ssd:Connectors>
{_connector("f_measured", "input", "N")}
{_connector("amplitude", "output", "V")}
{_connector("target", "output", "N")}
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="controller" startConnector="amplitude" endElement="muscle" endConnector="amplitude"/>
      <ssd:Connection startElement="muscle" startConnector="f" endElement="controller" endConnector="f_measured"/>
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation>
            <oms:FixedStepMaster description="oms-ma" stepSize="{STEP!r}" absoluteTolerance="0.0001" relativeTolerance="0.0001"/>
          </oms:SimulationInformation>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
  <ssd:Units>
{units}
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{STOP!r}"/>
</ssd:SystemStructureDescription>
'''


def write_ssp(out: Path, muscle: Path, controller: Path, muscle_params: dict | None = None) -> Path:
    """The SSP, with the muscle's bindings plus `muscle_params` (e.g. a fit's parameters)."""
    bindings = {**(muscle_params or {}), **MUSCLE_BINDINGS}
    for path in (muscle, controller):
        if not Path(path).is_file():
            raise ModelError(f"{path}: no such FMU for the system")
    io.write_bytes(out, io.zip_bytes({"SystemStructure.ssd": ssd_text(bindings).encode(),
                                      "resources/muscle.fmu": Path(muscle).read_bytes(),
                                      "resources/controller.fmu": Path(controller).read_bytes()}))
    return out


def build_system(build_dir: Path, muscle: Path) -> tuple[Path, Path]:
    """build/controller.fmu and build/closed_loop.ssp beside the muscle's FMU, and their
    native twins build/controller_native.fmu and build/closed_loop_native.ssp."""
    from muscle_fmu.system.native_controller import build_native_controller
    with io.build_lock(build_dir):
        build_python_fmu(MUSCLE_PY_SOURCE, build_dir / "muscle_py.fmu")
        controller = build_controller(build_dir / "controller.fmu")
        native = build_native_controller(build_dir / "controller_native.fmu", controller)
        write_ssp(build_dir / "closed_loop_native.ssp", muscle, native)
        return controller, write_ssp(build_dir / "closed_loop.ssp", muscle, controller)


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
