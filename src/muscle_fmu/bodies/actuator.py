"""The actuator as an FMI system: the muscle at an imposed length (mechanics = 1) pulling the
structure (a mass on a spring and a damper, build/structure.fmu), in build/actuator.ssp, and
the monolithic reference that integrates the reference muscle and the body in one solver.

The coupling (docs/bodies.md): structure.x -> muscle.x_in, structure.v -> muscle.v_in,
muscle.f -> structure.f. The body's position is a state, so neither FMU's output at a
communication point depends on the other's output at the same point: no algebraic loop.

Energy: the muscle's work on the body, the integral of f v, equals the body's kinetic and
spring energy plus the damper's dissipation, less their start values.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscle_fmu import files as io
from muscle_fmu.model import equations as eq
from muscle_fmu.model.params import resolve
from muscle_fmu.model.reference import (RTOL, breakpoints, integrate_piece, rest_state, rhs_factory,
                                        tolerances)
from muscle_fmu.model.stimulus import Charge, voltage_steps
from muscle_fmu.model.traces import output_times
from muscle_fmu.ssp.write import component, system_text
from muscle_fmu.bodies.structure import PARAMETERS as BODY_PARAMETERS

BODY = {n: v for n, (v, _, _) in BODY_PARAMETERS.items()}
# The muscle of the system: the paper's, at an imposed length, on a 1e3 N/m series element
# (a tendon and an attachment: the paper's 6.15e6 N/m series spring against a 20 g mass is a
# 1e5 rad/s mode that no explicit coupling at 1e-4 s resolves; docs/bodies.md)
MUSCLE = {"mechanics": 1.0, "k_s0": 1e3}
STOP, STEPS = 0.6, (1e-4, 1e-3)
COLUMNS = ("time", "x", "v", "f", "e_kin", "e_spring", "e_diss", "w_muscle")


@dataclass
class Motion:
    """The system's trajectory on a time grid: the columns of COLUMNS."""
    data: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def balance(self) -> np.ndarray:
        """The muscle's work less the body's energy gain and dissipation [J] at each time."""
        d = self.data
        return d["w_muscle"] - (d["e_kin"] + d["e_spring"] + d["e_diss"] - d["e_kin"][0] - d["e_spring"][0])


def body_values(body: dict | None) -> dict[str, float]:
    """The body's parameters: BODY updated by `body`, names checked."""
    out = dict(BODY)
    for name, value in (body or {}).items():
        if name not in BODY:
            raise eq.ModelError(f"body parameter {name!r}: expected one of {', '.join(BODY)}")
        out[name] = float(value)
    if not out["m"] > 0.0 or out["k"] < 0.0 or out["d"] < 0.0:
        raise eq.ModelError(f"body: m = {out['m']:g} kg, k = {out['k']:g} N/m, d = {out['d']:g} N.s/m; "
                            "expected m > 0, k >= 0, d >= 0")
    return out


def rest_force(p, x: float) -> float:
    """The resting muscle's tension with its end at x."""
    x_ce = eq.rest_x_ce(p, 0.0, x)
    return eq.end_tension(x_ce, eq.k_s(eq.active(0.0, x_ce, 1.0, p)[0], p), x)


def at_rest(muscle: dict | None, body: dict | None) -> dict[str, float]:
    """The body's parameters for a system at rest at its start: x_rest moved so that the spring
    balances the resting muscle at x_start (the paper's muscle rests at -1.9 % of f_max,
    -0.0165 N), v_start 0. A free mass (k = 0) is at rest only where that force is 0.
    (x_rest moves, not x_start: fmpy's SSP master gives the muscle the structure's x as it
    was before initialisation for the first step; with x_start 0 that is the right one.)"""
    p = resolve({**MUSCLE, **(muscle or {})})
    b = body_values(body)
    f0 = rest_force(p, b["x_start"])
    if b["k"] == 0.0:
        if abs(f0) > 0.0:
            raise eq.ModelError(f"a free mass (k = 0) is not at rest under the resting muscle's {f0:g} N; "
                                "give the body a spring (k > 0) or use rest=False")
        return {**b, "v_start": 0.0}
    return {**b, "x_rest": b["x_start"] - f0 / b["k"], "v_start": 0.0}


def reference(muscle: dict | None = None, body: dict | None = None, t_stop: float = STOP, dt_out: float = 1e-4,
              rtol: float = 1e-10, rest: bool = True) -> Motion:
    """The monolithic reference: the reference muscle's states, then the body's x, v and the
    energy integrals W (the integral of f v) and D (of d v^2), in one Radau solve on the
    pieces between the stimulus's edges and threshold crossings (model/reference.py). The
    system starts at rest (at_rest), as the SSP does; rest False: where `body` says."""
    p = resolve({**MUSCLE, **(muscle or {})})
    b = at_rest(muscle, body) if rest else body_values(body)
    if not eq.imposed(p):
        raise eq.ModelError("the actuator's muscle needs mechanics = 1 (its end is the body's position)")
    if p["k_p0"] > 0.0:
        raise eq.ModelError("k_p0 = %g: the actuator's reference does not locate k_p's stretch switch; "
                            "expected k_p0 = 0 (use f_pe for a passive force)" % p["k_p0"])
    charge = Charge.build(p, voltage_steps(p, ()))
    n = len(eq.state_names(p))
    muscle_rhs = rhs_factory(p, charge, end_of=lambda t, y: (y[n], y[n + 1]))

    def rhs(t, y):
        x, v = y[n], y[n + 1]
        f = _tension(p, y, n)
        acc = (f - b["k"] * (x - b["x_rest"]) - b["d"] * v) / b["m"]
        return [*muscle_rhs(t, y), v, acc, f * v, b["d"] * v * v]

    t_out = output_times(t_stop, dt_out)
    y = np.concatenate([rest_state(p, b["x_start"]), [b["x_start"], b["v_start"], 0.0, 0.0]])
    atol = tolerances(p, rtol) + [a * rtol / RTOL for a in (1e-15, 1e-14, 1e-17, 1e-17)]
    y_out = np.empty((len(t_out), len(y)))
    y_out[0] = y
    pts = breakpoints(p, charge, max(t_stop, t_out[-1]))
    for a, c in zip(pts[:-1], pts[1:]):
        y = integrate_piece(rhs, a, c, y, t_out, y_out, rtol, atol, "Radau")
    x, v = y_out[:, n], y_out[:, n + 1]
    return Motion({"time": t_out, "x": x, "v": v, "f": np.array([_tension(p, r, n) for r in y_out]),
                   "e_kin": 0.5 * b["m"] * v * v, "e_spring": 0.5 * b["k"] * (x - b["x_rest"]) ** 2,
                   "e_diss": y_out[:, n + 3], "w_muscle": y_out[:, n + 2]})


def _tension(p, y, n) -> float:
    names = eq.state_names(p)
    fc = y[names.index("fc")] if eq.capacity_on(p) else 1.0
    ca = y[names.index("Ca_act")] if eq.activation_on(p) else y[0]
    ks = eq.k_s(eq.active(ca, y[1], fc, p)[0], p)
    return eq.end_tension(y[1], ks, y[n])


# --- the FMI system ---------------------------------------------------------------------------

CONNECTIONS = [("structure", "x", "muscle", "x_in"), ("structure", "v", "muscle", "v_in"),
               ("muscle", "f", "structure", "f")]
STRUCTURE_OUTPUTS = ("x", "v", "e_kin", "e_spring", "e_diss", "w_in")


def ssd_text(muscle: dict, body: dict, step: float, stop: float) -> str:
    """The system; every input starts from the system's initial state (the muscle's end where
    the body starts, the body's force the resting muscle's), so a master's first step sees
    what its later ones would (SSP start values: ParameterBindings of the inputs)."""
    p = resolve(muscle)
    m = component("muscle", [("x_in", "input", "m"), ("v_in", "input", "m/s"), ("f", "output", "N")],
                  {**muscle, "x_in": body["x_start"], "v_in": body["v_start"]})
    units = {"x": "m", "v": "m/s", "e_kin": "J", "e_spring": "J", "e_diss": "J", "w_in": "J"}
    s = component("structure", [("f", "input", "N"), *((n, "output", units[n]) for n in STRUCTURE_OUTPUTS)],
                  {**body, "f": rest_force(p, body["x_start"])})
    return system_text("actuator", "a muscle at an imposed length pulling a mass on a spring and a damper",
                       [m, s], CONNECTIONS, step, stop, units=("N", "m", "m/s", "J"))


def write_ssp(out: Path, muscle_fmu: Path, structure_fmu: Path, muscle: dict | None = None,
              body: dict | None = None, step: float = STEPS[0], stop: float = STOP) -> Path:
    """build/actuator.ssp: both FMUs in resources/, the muscle's bindings (MUSCLE and `muscle`)
    and the body's (BODY and `body`, starting at rest: at_rest)."""
    for path in (muscle_fmu, structure_fmu):
        if not Path(path).is_file():
            raise eq.ModelError(f"{path}: no such FMU for the actuator")
    body = at_rest(muscle, body)
    bindings = {**MUSCLE, **(muscle or {})}
    resolve(bindings)                                     # names and values checked before writing
    text = ssd_text(bindings, body, step, stop)
    io.write_bytes(out, io.zip_bytes({"SystemStructure.ssd": text.encode(),
                                      "resources/muscle.fmu": Path(muscle_fmu).read_bytes(),
                                      "resources/structure.fmu": Path(structure_fmu).read_bytes()}))
    return out


def build_actuator(build_dir: Path, muscle_fmu: Path) -> list[Path]:
    """build/structure.fmu and build/actuator.ssp beside the muscle's FMU."""
    from muscle_fmu.bodies.structure import build_structure
    with io.build_lock(build_dir):
        structure = build_structure(build_dir / "structure.fmu")
        return [structure, write_ssp(build_dir / "actuator.ssp", muscle_fmu, structure)]


def run_fmpy(ssp: Path, step: float, stop: float = STOP) -> Motion:
    """fmpy's SSP master, started from the system's initial state (ssp.masters.simulate_fmpy:
    fmpy's simulate_ssp would start every connector at 0); fixed step, every output after the
    step under the step's start time: shifted here to the step's end."""
    from muscle_fmu.ssp.masters import simulate_fmpy
    from muscle_fmu.ssp.write import bindings_of
    bindings = bindings_of(ssp)
    r = simulate_fmpy(ssp, stop, step, bindings)
    t = np.asarray(r["time"]) + step
    keep = t <= stop + 1e-9 * step                 # its last row is past the stop time
    cols = {n: np.asarray(r[f"structure.{n}"])[keep] for n in STRUCTURE_OUTPUTS}
    body = body_values({k.split(".", 1)[1]: v for k, v in bindings.items()
                        if k.startswith("structure.") and k != "structure.f"})     # f: the input's start
    return _motion(t[keep], cols, np.asarray(r["muscle.f"])[keep], first=body)


def run_libcosim(ssp: Path, step: float, stop: float = STOP) -> Motion:
    """libcosim's fixed-step master on the same SSP (values after each step under its end)."""
    from muscle_fmu.ssp.masters import libcosim_series
    watched = [("structure", n) for n in STRUCTURE_OUTPUTS] + [("muscle", "f")]
    times, cols, finished = libcosim_series(ssp, ("muscle", "structure"), watched, stop, step)
    if not finished:
        raise eq.ModelError("libcosim: a component's step failed (its log says which call)")
    return _motion(np.asarray(times), dict(zip(STRUCTURE_OUTPUTS, map(np.asarray, cols))), np.asarray(cols[-1]),
                   first=None)


def _motion(t, cols, f, first) -> Motion:
    """A master's rows as a Motion, the muscle's work by the trapezoid rule on f v (the muscle's
    force and the body's velocity at the communication points)."""
    if first is not None and (len(t) == 0 or t[0] > 0.0):    # fmpy gives no row at t = 0
        t = np.concatenate([[0.0], t])
        start = {"x": first["x_start"], "v": first["v_start"], "e_kin": 0.5 * first["m"] * first["v_start"] ** 2,
                 "e_spring": 0.5 * first["k"] * (first["x_start"] - first["x_rest"]) ** 2, "e_diss": 0.0, "w_in": 0.0}
        cols = {n: np.concatenate([[start[n]], c]) for n, c in cols.items()}
        f = np.concatenate([[f[0]], f])
    power = f * cols["v"]
    w = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    return Motion({"time": t, "x": cols["x"], "v": cols["v"], "f": f, "e_kin": cols["e_kin"],
                   "e_spring": cols["e_spring"], "e_diss": cols["e_diss"], "w_muscle": w})
