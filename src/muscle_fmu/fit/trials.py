"""Measured trials for identification: CSV + optional sidecar JSON, checked line by line.

A trial CSV has a header line and columns `time` [s] and `f` [N], optionally
`x` [m], `v` [V], `i` [A], `stim` (a 0/1 stimulator gate) and `L` [m], the
imposed muscle(-tendon) length (larger is longer; it drives the model at an
imposed length, mechanics = 1, as x_in = -L); other names map onto these with
`columns` ({"f": "force_N", "L": "Lmtc [m]", ...}). Stimulation comes from, in
this order: a `v` column (the recorded electrode voltage), a `stim` gate
(pulse onsets and widths from its edges, amplitude from the sidecar or
fitted), or protocol fields in the sidecar (amplitude, frequency,
pulse_width, train_start, train_duration). The sidecar TRIAL.json may also
fix any parameter for that trial; keys that are not variable names are
ignored (recordings carry metadata), except inside an explicit "settings"
object, where an unknown name is an error.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import parse_number
from muscle_fmu.model.variables import SETTABLE

COLUMNS = ("time", "f", "x", "v", "i", "stim", "L")
LENGTH_KNOT_DT = 2.5e-3   # s: the imposed length's knots are block means over this (5 samples at 2 kHz)
# m: the knots' polyline may miss a block mean by this much: 7 times the block means' noise at
# rest on the rat records (0.06-0.08 um; their samples' 0.14-0.18 um). The force it moves is
# k_s times it, 4.4 mN at most on GMe2's trials (0.03 % of their peak; RMS 0.3-0.4 mN), and a
# trial at rest keeps 2 knots where it had one every 2.5 ms, each of which restarted the
# integrator (GMe2: ISOM 817 -> 54 knots a trial, QR 747 -> 163, SSC 1002 -> 326)
LENGTH_TOLERANCE = 5e-7
PROTOCOL_KEYS = ("amplitude", "frequency", "pulse_width", "train_start", "train_duration")


@dataclass
class Trial:
    file: str
    time: np.ndarray
    data: dict[str, np.ndarray]            # f, and any of x, v, i, stim
    settings: dict[str, float] = field(default_factory=dict)   # from the sidecar
    v_ext_steps: list[tuple[float, float]] = field(default_factory=list)
    ignored_keys: list[str] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)       # the sidecar's other keys, as recorded
    amplitude_known: bool = True
    length: tuple[np.ndarray, np.ndarray] | None = None   # knots (t, x_in) of the imposed length

    @property
    def name(self) -> str:
        return Path(self.file).stem

    def pulse_widths(self) -> list[float]:
        """Widths of the gate's pulses (empty unless stimulated through a gate)."""
        if "stim" not in self.data or "v" in self.data:
            return []
        return [b[0] - a[0] for a, b in zip(self.v_ext_steps[::2], self.v_ext_steps[1::2])]


def read_table(path: Path, columns: dict[str, str]) -> dict[str, np.ndarray]:
    """The mapped columns of a CSV, every value checked, errors naming line and column."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [(n, r) for n, r in enumerate(csv.reader(fh), start=1) if r and not r[0].startswith("#")]
    if not rows:
        raise ModelError(f"{path}: empty file; expected a header line and data")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    index = {}
    for key in COLUMNS:
        name = columns.get(key, key)
        if name in header:
            index[key] = header.index(name)
    for key in ("time", "f"):
        if key not in index:
            raise ModelError(f"{path}: line {header_line}: missing column '{columns.get(key, key)}' "
                             f"(have: {', '.join(header)}); map it with --columns {key}=NAME")
    out = {k: np.empty(len(rows) - 1) for k in index}
    for k, (line, row) in enumerate(rows[1:]):
        for key, col in index.items():
            where = f"{path}: line {line}, column '{header[col]}'"
            if col >= len(row):
                raise ModelError(f"{where}: missing value")
            out[key][k] = parse_number(row[col].strip(), where)
        if k > 0 and not out["time"][k] > out["time"][k - 1]:
            raise ModelError(f"{path}: line {line}, column '{header[index['time']]}': time "
                             f"{out['time'][k]:g} s is not after the previous {out['time'][k - 1]:g} s; "
                             "expected strictly increasing times")
    if len(rows) < 3:
        raise ModelError(f"{path}: only {len(rows) - 1} data lines; expected at least 2")
    return out


def read_sidecar(path: Path) -> tuple[dict[str, float], list[str], dict]:
    side = path.with_suffix(".json")
    if not side.exists():
        return {}, [], {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ModelError(f"{side}: line {e.lineno}, column {e.colno}: {e.msg}") from None
    settings, ignored = {}, []
    metadata = {k: v for k, v in data.items() if k != "settings" and k not in SETTABLE}
    strict = data.get("settings", {})
    for name in strict:
        if name not in SETTABLE:
            raise ModelError(f"{side}: unknown parameter '{name}' in \"settings\"; "
                             f"expected one of {', '.join(SETTABLE)}")
    for name, value in {**{k: v for k, v in data.items() if k != "settings"}, **strict}.items():
        if name in SETTABLE and isinstance(value, (int, float)) and not isinstance(value, bool):
            settings[name] = float(value)
        else:
            ignored.append(name)
    return settings, ignored, metadata


def gate_pulses(time: np.ndarray, stim: np.ndarray) -> list[tuple[float, float]]:
    """(onset, width) of each high phase of a 0/1 gate: from the first high sample to the first low one."""
    high = stim > 0.5
    rise = np.nonzero(high[1:] & ~high[:-1])[0] + 1
    fall = np.nonzero(~high[1:] & high[:-1])[0] + 1
    if high[0]:
        rise = np.insert(rise, 0, 0)
    pulses = []
    for r in rise:
        f = fall[fall > r]
        end = time[f[0]] if len(f) else time[-1]
        pulses.append((float(time[r]), float(end - time[r])))
    return pulses


def pulse_steps(pulses, amplitude: float) -> list[tuple[float, float]]:
    steps = []
    for onset, width in pulses:
        steps += [(onset, amplitude), (onset + width, 0.0)]
    return steps


def voltage_steps(time: np.ndarray, v: np.ndarray) -> list[tuple[float, float]]:
    """A recorded voltage as steps at the samples where it changes."""
    change = np.nonzero(np.diff(v) != 0.0)[0] + 1
    steps = [(float(time[k]), float(v[k])) for k in change]
    if v[0] != 0.0:
        steps.insert(0, (float(time[0]), float(v[0])))
    return steps


def load(path: str | Path, columns: dict[str, str] | None = None) -> Trial:
    path = Path(path)
    if not path.exists():
        raise ModelError(f"{path}: no such file")
    table = read_table(path, columns or {})
    settings, ignored, metadata = read_sidecar(path)
    time = table.pop("time")
    trial = Trial(str(path), time, table, settings, ignored_keys=ignored, metadata=metadata)
    if "L" in table:
        trial.length = length_knots(time, table["L"])
    if "v" in table:
        trial.v_ext_steps = voltage_steps(time, table["v"])   # the recorded voltage is all the stimulation
    elif "stim" in table:
        pulses = gate_pulses(time, table["stim"])
        if not pulses:
            raise ModelError(f"{path}: the stim column never goes high; no stimulation to fit against")
        trial.amplitude_known = "amplitude" in settings
        trial.v_ext_steps = pulse_steps(pulses, 1.0)   # unit pulses, scaled by amplitude per run
    elif not any(k in settings for k in PROTOCOL_KEYS):
        raise ModelError(f"{path}: no stimulation information: expected a 'v' or 'stim' column, or "
                         f"protocol fields ({', '.join(PROTOCOL_KEYS)}) in {path.with_suffix('.json').name}")
    return trial


def length_knots(time: np.ndarray, length: np.ndarray, dt: float = LENGTH_KNOT_DT,
                 tolerance: float = LENGTH_TOLERANCE):
    """Knots (t, x_in) of the imposed length: block means of -L over about dt, with the first
    and last samples' blocks pinned to the record's ends, so the model starts at rest at the
    trial's first length and the motor's sample noise does not become a velocity; then
    only the knots the line through the others misses by more than `tolerance` (simplify)."""
    step = float(np.median(np.diff(time)))
    n = max(1, int(round(dt / step)))
    m = (len(time) // n) * n
    tb = time[:m].reshape(-1, n).mean(axis=1)
    xb = -length[:m].reshape(-1, n).mean(axis=1)
    t = np.concatenate([[time[0]], tb, [time[-1]]]) if m else np.array([time[0], time[-1]])
    x = np.concatenate([[xb[0]], xb, [-length[-n:].mean()]]) if m else -np.array([length[0], length[-1]])
    keep = np.concatenate([[True], np.diff(t) > 0.0])
    t, x = t[keep], x[keep]
    t[0] = max(t[0], 0.0)
    keep = simplify(t, x, tolerance) if tolerance > 0.0 else slice(None)
    return t[keep], x[keep]


def simplify(t: np.ndarray, x: np.ndarray, tolerance: float) -> np.ndarray:
    """Which knots to keep so that the polyline through them is within `tolerance` of every
    knot (Ramer-Douglas-Peucker): the ends, and recursively the knot farthest from the chord
    of its interval while that is farther than the tolerance."""
    keep = np.zeros(len(t), dtype=bool)
    keep[[0, -1]] = True
    todo = [(0, len(t) - 1)]
    while todo:
        a, b = todo.pop()
        if b - a < 2:
            continue
        chord = x[a] + (x[b] - x[a]) * (t[a + 1:b] - t[a]) / (t[b] - t[a])
        off = np.abs(x[a + 1:b] - chord)
        k = int(np.argmax(off))
        if off[k] > tolerance:
            k += a + 1
            keep[k] = True
            todo += [(a, k), (k, b)]
    return keep


def group_by(trials: list[Trial], key: str | None) -> list[tuple[str, list[Trial]]]:
    """(name, trials) of each group: the trials whose sidecars give `key` the same value (an
    animal, a day), in order of first appearance; without a key, every trial on its own."""
    if key is None:
        return [(tr.name, [tr]) for tr in trials]
    groups: dict[str, list[Trial]] = {}
    for tr in trials:
        if key not in tr.metadata:
            raise ModelError(f"{tr.file}: its sidecar {Path(tr.file).with_suffix('.json').name} has no "
                             f"\"{key}\"; expected it in every trial's sidecar with --group-by {key}")
        groups.setdefault(str(tr.metadata[key]), []).append(tr)
    return list(groups.items())


def stimulation(trial: Trial, settings: dict) -> tuple[dict[str, float], list[tuple[float, float]]]:
    """Settings and v_ext steps for one model run of this trial: a recorded voltage or a
    gate drives v_ext (the gate's unit pulses scaled by `amplitude`) with the generator off."""
    if trial.length is not None:
        settings = {**settings, "mechanics": 1.0}
    if "v" in trial.data:
        return {**settings, "amplitude": 0.0}, list(trial.v_ext_steps)
    if "stim" in trial.data:
        amp = settings["amplitude"]
        return {**settings, "amplitude": 0.0}, [(t, v * amp) for t, v in trial.v_ext_steps]
    return dict(settings), []


def pulse_onsets(trial: Trial, settings: dict) -> list[float]:
    """The times the trial's pulses begin: its gate's or recorded voltage's rising edges, or
    the generator's train_start + k/frequency while earlier than the train's end."""
    if trial.v_ext_steps:
        return [t for (_, a), (t, b) in zip([(0.0, 0.0)] + trial.v_ext_steps, trial.v_ext_steps)
                if a == 0.0 and b != 0.0]
    f, d, t0 = settings.get("frequency", 0.0), settings.get("train_duration", 0.0), settings.get("train_start", 0.0)
    if f <= 0.0 or d <= 0.0 or settings.get("amplitude", 1.0) == 0.0:
        return []
    return [t0 + k / f for k in range(int(math.ceil(d * f - 1e-9)))]


def first_stimulus(trial: Trial, settings: dict) -> float:
    """The time of the trial's first stimulus (its gate, recorded voltage or protocol)."""
    if trial.v_ext_steps:
        return min(t for t, v in trial.v_ext_steps if v != 0.0)
    return settings.get("train_start", 0.0)


def resample(trial: Trial, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Block means of the force over blocks of about `dt` (never finer than the data),
    at the blocks' mean times (> 0): fine sampling costs nothing and averages noise."""
    t, f = trial.time, trial.data["f"]
    step = float(np.median(np.diff(t)))
    n = max(1, int(round(dt / step)))
    m = (len(t) // n) * n
    tb = t[:m].reshape(-1, n).mean(axis=1)
    fb = f[:m].reshape(-1, n).mean(axis=1)
    keep = tb > 0.0
    return tb[keep], fb[keep]

