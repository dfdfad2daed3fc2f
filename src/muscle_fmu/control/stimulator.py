"""build/stimulator.fmu: a small native C Co-Simulation FMU that plays a pulse schedule
(plan.csv of `muscle-fmu plan`) as the electrode voltage v_ext (fmu_src/stimulator/, over
the shared glue fmu_src/small_cs/), and build/plan.ssp: the stimulator driving the muscle.

The schedule is a file, not a table of parameters: FMI 2.0 has no arrays, a table of scalar
parameters would fix the number of pulses and fill the modelDescription, and a file is read
once at initialisation and checked there row by row (the error names the row and the
value). The `schedule` parameter names a file in the FMU's resources/ (default plan.csv,
which the FMU carries) or an absolute path.
"""
from __future__ import annotations

import hashlib
import uuid
from pathlib import Path
from xml.sax.saxutils import quoteattr

from muscle_fmu import __version__, files as io
from muscle_fmu.fmu.build import PLATFORMS, library
from muscle_fmu.fmu.model_description import base_unit_attrs
from muscle_fmu.model.params import resolve
from muscle_fmu.model.variables import INPUT_VOLTS
from muscle_fmu.control.schedule import Schedule
from muscle_fmu.control.native_controller import small_cs_sources

IDENTIFIER = "stimulator"
STEP = 2e-4          # s: divides the 50 Hz grid's onsets and the 0.4 ms widths
# (name, value reference, type, causality, variability, initial, start, unit, description)
VARIABLES = [
    ("schedule", 0, "String", "parameter", "fixed", None, "plan.csv", None,
     "the pulse schedule: a CSV (onset_s, width_s, amplitude_V per row) in resources/, or an absolute path"),
    ("v_ext", 1, "Real", "output", "discrete", "calculated", None, "V",
     "electrode voltage: the amplitude of the pulse under way, else 0"),
    ("v_max", 2, "Real", "parameter", "fixed", None, INPUT_VOLTS, "V",
     "largest |amplitude| the schedule may hold (the stimulator's range)"),
    ("n_pulses", 3, "Integer", "calculatedParameter", "fixed", "calculated", None, None,
     "the number of pulses in the schedule"),
]


def scalar_variable(name, vr, kind, causality, variability, initial, start, unit, description) -> str:
    attrs = f'name="{name}" valueReference="{vr}" causality="{causality}" variability="{variability}"'
    attrs += f' initial="{initial}"' if initial else ""
    inner = (f' unit="{unit}"' if unit else "") + (f" start={quoteattr(str(start))}" if start is not None else "")
    return (f"    <ScalarVariable {attrs} description={quoteattr(description)}>\n"
            f"      <{kind}{inner}/>\n    </ScalarVariable>")


def model_description(guid: str, c_files: list[str]) -> str:
    index = {v[0]: k + 1 for k, v in enumerate(VARIABLES)}
    outputs = f'      <Unknown index="{index["v_ext"]}" dependencies=""/>'
    given = f'{index["schedule"]} {index["v_max"]}'
    initial = "\n".join(f'      <Unknown index="{index[n]}" dependencies="{given}"/>' for n in ("v_ext", "n_pulses"))
    return small_cs_description(IDENTIFIER, guid, "plays a pulse schedule as the electrode voltage v_ext", c_files,
                                ("V",), VARIABLES, outputs, initial, f'stopTime="1.5" stepSize="{STEP!r}"')


def small_cs_description(identifier: str, guid: str, description: str, c_files: list[str], units, variables,
                         outputs: str, initial: str, experiment: str) -> str:
    """The modelDescription of a small native CS FMU: its variables (scalar_variable rows), units,
    the Outputs and InitialUnknowns (Unknown lines) and the DefaultExperiment's attributes."""
    sources = "\n".join(f'      <File name="{f}"/>' for f in c_files)
    unit_defs = "\n".join(f'    <Unit name="{u}"><BaseUnit {base_unit_attrs(u)}/></Unit>' for u in units)
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{guid}"
  description="{description}" generationTool="muscle-fmu {__version__}"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{identifier}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false"
    canSerializeFMUstate="false" canNotUseMemoryManagementFunctions="false" providesDirectionalDerivative="false">
    <SourceFiles>
{sources}
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
{unit_defs}
  </UnitDefinitions>
  <DefaultExperiment startTime="0" {experiment}/>
  <ModelVariables>
{chr(10).join(scalar_variable(*v) for v in variables)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outputs}
    </Outputs>
    <InitialUnknowns>
{initial}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


def build_stimulator(out: Path, schedule: Schedule | None = None, p: dict | None = None,
                     gen: Path | None = None) -> Path:
    """The FMU, with `schedule` (or none) as resources/plan.csv; compiled once per source change
    (in `gen`, default gen/ beside `out`)."""
    plan = (schedule or Schedule.empty()).csv_text(p or resolve({})).encode()
    return build_small_cs(out, IDENTIFIER, model_description, {"resources/plan.csv": plan}, gen)


def build_small_cs(out: Path, identifier: str, description, extra: dict[str, bytes] | None = None,
                   gen: Path | None = None) -> Path:
    """A small native CS FMU from fmu_src/<identifier>/ and the shared glue: its GUID hashes the
    description and the sources (written to <identifier>_guid.h as <IDENTIFIER>_GUID),
    `description(guid, c_files)` gives the modelDescription, `extra` more members."""
    files = small_cs_sources(identifier)
    h = hashlib.sha256(description("{}", []).encode())
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    guid = "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"
    gen = (gen or out.parent / "gen") / identifier
    gen.mkdir(parents=True, exist_ok=True)
    header = f"{identifier}_guid.h"
    io.write_text(gen / header, f'/* Generated by muscle-fmu build. */\n#define {identifier.upper()}_GUID "{guid}"\n')
    members = {}
    for platform in (PLATFORMS["linux64"], PLATFORMS["win64"]):
        if platform.available():
            lib = library(platform, files, gen, guid, identifier)
            members[f"binaries/{platform.name}/{lib.name}"] = lib.read_bytes()
    c_files = [f.name for f in files if f.suffix == ".c"]
    members = {"modelDescription.xml": description(guid, c_files).encode(), **members,
               **{f"sources/{f.name}": f.read_bytes() for f in files},
               f"sources/{header}": (gen / header).read_bytes(), **(extra or {})}
    io.write_bytes(out, io.zip_bytes(members))
    return out
