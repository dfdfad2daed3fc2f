"""modelDescription.xml of the FMI 3.0 FMU, and its sources/buildDescription.xml, from the
same variable table and structure.py as the FMI 2.0 one (model_description.py). FMI 3.0
names variables, derivatives and dependencies by value reference, not by index, and each
event indicator is a variable (<EventIndicator>)."""
from __future__ import annotations

from xml.sax.saxutils import quoteattr

from muscle_fmu import __version__
from muscle_fmu.fmu import structure
from muscle_fmu.fmu.model_description import (DEFAULT_EXPERIMENT, DESCRIPTION, MODEL_IDENTIFIER, kind_attrs,
                                              log_categories, unit_definitions, value_attrs)
from muscle_fmu.model.variables import VALUE_REFERENCE, VARIABLES, Var

# FMI 3.0 folder of each platform's binary (the 2.0 names are linux64, win64)
BINARY_FOLDERS = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}

COMMON = ('canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true" '
          'providesAdjointDerivatives="false"')
# Event Mode in CS: the host sees every pulse edge, delayed edge and threshold crossing; with
# earlyReturnAllowed a step ends at the first of them inside it. No intermediate update.
CO_SIMULATION = ('canHandleVariableCommunicationStepSize="true" hasEventMode="true" '
                 'mightReturnEarlyFromDoStep="true" canReturnEarlyAfterIntermediateUpdate="false" '
                 'providesIntermediateUpdate="false"')


def _variable(v: Var) -> str:
    derivative = v.derivative_of and str(VALUE_REFERENCE[v.derivative_of])
    return f"    <Float64 {' '.join(kind_attrs(v) + value_attrs(v, derivative))}/>"


def _deps(names) -> str:
    return " ".join(str(VALUE_REFERENCE[n]) for n in sorted(names, key=VALUE_REFERENCE.get))


def _unknown(element: str, name: str, deps) -> str:
    return f'    <{element} valueReference="{VALUE_REFERENCE[name]}" dependencies="{_deps(deps)}"/>'


def _model_structure() -> list[str]:
    out = ["  <ModelStructure>"]
    out += [_unknown("Output", n, structure.CONTINUOUS[n]) for n in structure.OUTPUTS]
    out += [_unknown("ContinuousStateDerivative", n, structure.CONTINUOUS[n]) for n in structure.DERIVATIVES]
    out += [_unknown("InitialUnknown", n, structure.initial(n))
            for n in sorted(structure.initial_unknowns(), key=VALUE_REFERENCE.get)]
    out += [_unknown("EventIndicator", n, structure.CONTINUOUS[n]) for n in structure.INDICATORS]
    return out + ["  </ModelStructure>"]


def text(token: str) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="muscle" instantiationToken="{token}"',
        f'  description={quoteattr(DESCRIPTION)}',
        f'  generationTool="muscle-fmu {__version__}" variableNamingConvention="structured">',
        f'  <ModelExchange modelIdentifier="{MODEL_IDENTIFIER}" {COMMON} needsCompletedIntegratorStep="true"/>',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" {COMMON} {CO_SIMULATION}/>',
        *unit_definitions(), *log_categories(), DEFAULT_EXPERIMENT,
        "  <ModelVariables>",
        *[_variable(v) for v in VARIABLES],
        "  </ModelVariables>",
        *_model_structure(),
        "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(sources: list[str]) -> str:
    """sources/buildDescription.xml: one source set, the C files, C99 (FMI 3.0, section 2.5)."""
    files = "".join(f'\n      <SourceFile name="{s}"/>' for s in sources)
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f'  <BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}">',
        f'    <SourceFileSet language="C99">{files}',
        "    </SourceFileSet>",
        "  </BuildConfiguration>",
        "</fmiBuildDescription>", ""])
