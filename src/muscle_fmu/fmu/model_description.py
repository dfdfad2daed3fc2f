"""modelDescription.xml, generated from the variable table and structure.py."""
from __future__ import annotations

from xml.sax.saxutils import quoteattr

from muscle_fmu import __version__

from muscle_fmu.fmu import structure
from muscle_fmu.model.variables import VALUE_REFERENCE, VARIABLES, Var

MODEL_IDENTIFIER = "muscle"
EVENT_INDICATORS = len(structure.INDICATORS)   # the stretch switch x; the release switch is a time event
LOG_CATEGORIES = {
    "logEvents": "pulse edges, delayed edges and threshold events",
    "logStatusWarning": "warnings",
    "logStatusError": "errors: the call, the variable and what was expected",
    "logAll": "everything",
}

# Unit -> (SI base-unit exponents, factor): value in SI = factor * value in unit.
UNITS = {
    "Ohm": ({"kg": 1, "m": 2, "s": -3, "A": -2}, 1.0),
    "F": ({"kg": -1, "m": -2, "s": 4, "A": 2}, 1.0),
    "s": ({"s": 1}, 1.0),
    "C": ({"s": 1, "A": 1}, 1.0),
    "mol/(L.s.C)": ({"mol": 1, "m": -3, "s": -2, "A": -1}, 1000.0),
    "1": ({}, 1.0),
    "mol/L": ({"mol": 1, "m": -3}, 1000.0),
    "L/mol": ({"mol": -1, "m": 3}, 0.001),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "1/m": ({"m": -1}, 1.0),
    "s/m": ({"s": 1, "m": -1}, 1.0),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0),
    "1/C": ({"s": -1, "A": -1}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "A": ({"A": 1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "mol/(L.s)": ({"mol": 1, "m": -3, "s": -1}, 1000.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "kg": ({"kg": 1}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "1/J": ({"kg": -1, "m": -2, "s": 2}, 1.0),
    "1/s": ({"s": -1}, 1.0),
}


def index(name: str) -> int:
    return VALUE_REFERENCE[name] + 1      # ScalarVariable indices are 1-based


def base_unit_attrs(unit: str) -> str:
    """SI exponents (and factor) of a unit as XML attributes, for FMI and SSP alike."""
    exps, factor = UNITS[unit]
    attrs = " ".join(f'{k}="{e}"' for k, e in exps.items())
    return attrs + (f' factor="{factor:g}"' if factor != 1.0 else "")


DESCRIPTION = ("Skeletal-muscle contraction under electrical stimulation: RC membrane, dead time and "
               "calcium, contractile element with viscosity and springs")
DEFAULT_EXPERIMENT = '  <DefaultExperiment startTime="0" stopTime="0.6" tolerance="1e-06" stepSize="0.0001"/>'


def log_categories() -> list[str]:
    return ["  <LogCategories>",
            *[f'    <Category name="{k}" description={quoteattr(d)}/>' for k, d in LOG_CATEGORIES.items()],
            "  </LogCategories>"]


def unit_definitions() -> list[str]:
    used = sorted({v.unit for v in VARIABLES})
    out = ["  <UnitDefinitions>"]
    out += [f"    <Unit name={quoteattr(u)}><BaseUnit {base_unit_attrs(u)}/></Unit>" for u in used]
    return out + ["  </UnitDefinitions>"]


def value_attrs(v: Var, derivative: str | None) -> list[str]:
    """unit, start, min/max (parameters and inputs), nominal and derivative (by `derivative`)."""
    a = [f"unit={quoteattr(v.unit)}"]
    if v.start is not None:
        a.append(f'start="{v.start!r}"')
    if v.causality in ("parameter", "input"):
        if v.low > -float("inf"):
            a.append(f'min="{v.low!r}"')
        if v.high < float("inf"):
            a.append(f'max="{v.high!r}"')
    if v.nominal is not None:
        a.append(f'nominal="{v.nominal!r}"')
    if derivative:
        a.append(f'derivative="{derivative}"')
    return a


def kind_attrs(v: Var) -> list[str]:
    """name, valueReference, description, causality, variability, initial."""
    attrs = [f"name={quoteattr(v.name)}", f'valueReference="{VALUE_REFERENCE[v.name]}"',
             f"description={quoteattr(v.description)}", f'causality="{v.causality}"',
             f'variability="{v.variability}"']
    if v.causality == "parameter":
        attrs.append('initial="exact"')
    elif v.causality in ("output", "local"):
        attrs.append('initial="calculated"')
    return attrs


def _scalar_variable(v: Var) -> str:
    real = " ".join(value_attrs(v, v.derivative_of and str(index(v.derivative_of))))
    return f"    <ScalarVariable {' '.join(kind_attrs(v))}>\n      <Real {real}/>\n    </ScalarVariable>"


def _deps(names) -> str:
    return " ".join(str(i) for i in sorted(index(n) for n in names))


def _model_structure() -> list[str]:
    out = ["  <ModelStructure>", "    <Outputs>"]
    out += [f'      <Unknown index="{index(n)}" dependencies="{_deps(structure.CONTINUOUS[n])}"/>'
            for n in structure.OUTPUTS]
    out += ["    </Outputs>", "    <Derivatives>"]
    out += [f'      <Unknown index="{index(n)}" dependencies="{_deps(structure.CONTINUOUS[n])}"/>'
            for n in structure.DERIVATIVES]
    out += ["    </Derivatives>", "    <InitialUnknowns>"]
    out += [f'      <Unknown index="{index(n)}" dependencies="{_deps(structure.initial(n))}"/>'
            for n in sorted(structure.initial_unknowns(), key=index)]
    return out + ["    </InitialUnknowns>", "  </ModelStructure>"]


def _source_files(sources: list[str]) -> str:
    files = "".join(f'\n      <File name="{s}"/>' for s in sources)
    return f"    <SourceFiles>{files}\n    </SourceFiles>"


COMMON = ('needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" '
          'canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="true" '
          'canSerializeFMUstate="true" providesDirectionalDerivative="true"')


def text(guid: str, sources: list[str]) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="muscle" guid="{guid}"',
        f'  description={quoteattr(DESCRIPTION)}',
        f'  generationTool="muscle-fmu {__version__}" variableNamingConvention="structured"',
        f'  numberOfEventIndicators="{EVENT_INDICATORS}">',
        f'  <ModelExchange modelIdentifier="{MODEL_IDENTIFIER}" {COMMON} '
        'completedIntegratorStepNotNeeded="false">',
        _source_files(sources), "  </ModelExchange>",
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" {COMMON} '
        'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
        'maxOutputDerivativeOrder="0" canRunAsynchronuously="false">',
        _source_files(sources), "  </CoSimulation>",
        *unit_definitions(),
        *log_categories(), DEFAULT_EXPERIMENT,
        "  <ModelVariables>",
        *[_scalar_variable(v) for v in VARIABLES],
        "  </ModelVariables>",
        *_model_structure(),
        "</fmiModelDescription>", ""]
    return "\n".join(lines)
