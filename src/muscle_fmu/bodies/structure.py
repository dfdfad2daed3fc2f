"""build/structure.fmu: what a muscle drives, a mass on a spring and a damper (the paper's load
spring k_l with inertia and losses), a small native C Co-Simulation FMU (fmu_src/structure/,
over the shared glue fmu_src/small_cs/). The muscle's tension `f` goes in; the position `x`
(the muscle's end displacement, shortening positive: the muscle's x_in) and the velocity `v`
(its v_in) come out, with the energy terms that make the balance checkable:
w_in = e_kin + e_spring + e_diss less their start values.

    m dv/dt = f - k (x - x_rest) - d v

Each step is exact for the held force (fmu_src/structure/structure.c), so a master's error
is the coupling's alone. No Model Exchange: a body in ME is a host's own equations, and a
system of FMUs here is co-simulated (docs/bodies.md).
"""
from __future__ import annotations

from pathlib import Path

from muscle_fmu.control.stimulator import build_small_cs, small_cs_description

IDENTIFIER = "structure"
PARAMETERS = {"m": (0.02, "kg", "the mass"),
              "k": (100.0, "N/m", "the spring's stiffness (the paper's load spring k_l)"),
              "d": (0.1, "N.s/m", "the damper's coefficient"),
              "x_rest": (0.0, "m", "the spring's rest position"),
              "x_start": (0.0, "m", "the position at the start"),
              "v_start": (0.0, "m/s", "the velocity at the start")}
OUTPUTS = {"x": ("m", "the position: the muscle's end displacement, shortening positive"),
           "v": ("m/s", "the velocity dx/dt"),
           "e_kin": ("J", "kinetic energy m v^2/2"),
           "e_spring": ("J", "the spring's energy k (x - x_rest)^2/2"),
           "e_diss": ("J", "energy the damper has dissipated since the start"),
           "w_in": ("J", "work the input force has done since the start")}
UNITS = ("kg", "N/m", "N.s/m", "m", "m/s", "N", "J")


def variables() -> list[tuple]:
    """(name, value reference, type, causality, variability, initial, start, unit, description),
    in fmu_src/structure/structure.c's order of value references."""
    rows = [(n, None, "Real", "parameter", "fixed", None, v, u, d) for n, (v, u, d) in PARAMETERS.items()]
    rows.append(("f", None, "Real", "input", "continuous", None, 0.0, "N",
                 "the muscle's tension, pulling the mass in +x (held over a step)"))
    rows += [(n, None, "Real", "output", "continuous", "calculated", None, u, d) for n, (u, d) in OUTPUTS.items()]
    return [(r[0], k, *r[2:]) for k, r in enumerate(rows)]


def model_description(guid: str, c_files: list[str]) -> str:
    rows = variables()
    index = {r[0]: k + 1 for k, r in enumerate(rows)}
    starts = " ".join(str(index[n]) for n in PARAMETERS)
    outputs = "\n".join(f'      <Unknown index="{index[n]}" dependencies=""/>' for n in OUTPUTS)
    initial = "\n".join(f'      <Unknown index="{index[n]}" dependencies="{starts}"/>' for n in OUTPUTS)
    return small_cs_description(IDENTIFIER, guid, "a mass on a spring and a damper, pulled by a muscle's force",
                                c_files, UNITS, rows, outputs, initial, 'stopTime="1" stepSize="0.0001"')


def build_structure(out: Path, gen: Path | None = None) -> Path:
    """build/structure.fmu, compiled once per source change."""
    return build_small_cs(out, IDENTIFIER, model_description, None, gen)
