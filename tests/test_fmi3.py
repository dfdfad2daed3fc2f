"""build/muscle_fmi3.fmu: the FMI 3.0 FMU over the same core as the 2.0 one. Its archive,
modelDescription (the FMI 3.0 schema fmpy ships, the variable table, the dependencies of
structure.py), its exports, its build from sources/, the same numbers as FMI 2.0, and
Co-Simulation in Event Mode."""
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from lxml import etree

from fmu_util import open_fmu, open_fmu3, rebuilt_with_fmpy, start, start3, steps
from muscle_fmu.fmu import build, structure
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.variables import VALUE_REFERENCE as VR, VARIABLES

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3ModelDescription.xsd"


def test_archive_holds_both_platforms_sources_and_documentation(fmu3_path):
    names = set(zipfile.ZipFile(fmu3_path).namelist())
    expected = {"modelDescription.xml", "binaries/x86_64-linux/muscle.so", "sources/buildDescription.xml",
                "documentation/index.html", "sources/guid.h", "model.png"}
    if build.PLATFORMS["win64"].available():
        expected.add("binaries/x86_64-windows/muscle.dll")
    shared = {f"sources/{p.name}" for p in build.sources(ROOT / "fmu_src", "3.0")}
    assert expected | shared <= names
    assert "sources/fmi2.c" not in names and "sources/fmi3.c" in names
    assert not any("batch" in n for n in names)


def test_model_description_validates_against_the_fmi3_schema(fmu3_path):
    xml = etree.fromstring(zipfile.ZipFile(fmu3_path).read("modelDescription.xml"))
    schema = etree.XMLSchema(file=str(SCHEMA))
    assert schema.validate(xml), schema.error_log
    assert validate_fmu(str(fmu3_path)) == []        # fmpy's own checks: structure, units, names


def test_model_description_is_the_variable_table(fmu3_path):
    md = read_model_description(str(fmu3_path))
    assert md.fmiVersion == "3.0" and md.guid == read_model_description(str(build.project_root() / "build"
                                                                            / "muscle.fmu")).guid
    me, cs = md.modelExchange, md.coSimulation
    assert me.modelIdentifier == cs.modelIdentifier == "muscle"
    assert cs.hasEventMode and cs.mightReturnEarlyFromDoStep and not cs.canReturnEarlyAfterIntermediateUpdate
    xml = etree.fromstring(zipfile.ZipFile(fmu3_path).read("modelDescription.xml"))
    for kind in ("ModelExchange", "CoSimulation"):            # fmpy 0.3 does not read these for 3.0
        assert xml.find(kind).get("providesDirectionalDerivatives") == "true"
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in VARIABLES]
    for var in VARIABLES:
        v = by_name[var.name]
        assert (v.type, v.valueReference, v.causality, v.unit) == ("Float64", VR[var.name], var.causality, var.unit)
        if var.start is not None:
            assert float(v.start) == var.start
        if var.causality in ("parameter", "input") and np.isfinite(var.low):
            assert float(v.min) == var.low
    assert by_name["der(x_ce_rel)"].derivative is by_name["x_ce_rel"]


def test_model_structure_lists_the_dependencies_by_value_reference(fmu3_path):
    md = read_model_description(str(fmu3_path))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs + md.derivatives}
    assert [u.variable.name for u in md.outputs] == structure.OUTPUTS
    assert [u.variable.name for u in md.derivatives] == structure.DERIVATIVES
    for name, known in deps.items():
        assert known == set(structure.CONTINUOUS[name]), name
    assert {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns} == {
        n: structure.initial(n) for n in structure.initial_unknowns()}
    assert [u.variable.name for u in md.eventIndicators] == structure.INDICATORS == ["stretch"]


def test_only_fmi3_symbols_are_exported(fmu3_path, tmp_path):
    lib = tmp_path / "muscle.so"
    lib.write_bytes(zipfile.ZipFile(fmu3_path).read("binaries/x86_64-linux/muscle.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TDBR"}
    header = (build.fmi_headers() / "fmi3Functions.h").read_text()
    declared = {w.split()[-1].rstrip(";") for w in header.splitlines() if w.strip().startswith("FMI3_Export")}
    assert symbols == declared and len(declared) == 75


def test_fmpy_builds_a_working_binary_from_sources(fmu3_path, tmp_path):
    """fmpy's build (CMake over sources/buildDescription.xml) gives the same numbers."""
    unzipped = rebuilt_with_fmpy(fmu3_path, tmp_path)
    assert (unzipped / "binaries" / "x86_64-linux" / "muscle.so").exists()
    rebuilt = simulate_fmu(unzipped, {}, 0.6, "CoSimulation", 1e-3)
    original = simulate_fmu(fmu3_path, {}, 0.6, "CoSimulation", 1e-3)
    assert rebuilt["f"].max() == pytest.approx(0.70, abs=0.01)
    assert np.abs(rebuilt["f"] - original["f"]).max() < 1e-9


@pytest.mark.parametrize("mode", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("name", ["tetanus", "preload_stretched", "external_dc"])
def test_fmi3_computes_what_fmi2_computes(fmu_path, fmu3_path, mode, name):
    """The same protocol through both FMUs in fmpy: the glue adds nothing to the numbers."""
    p = load_all()[name]
    two = simulate_fmu(fmu_path, p.settings, p.stop_time, mode, 1e-4, p.v_ext)
    three = simulate_fmu(fmu3_path, p.settings, p.stop_time, mode, 1e-4, p.v_ext)
    assert len(two.time) == len(three.time) and np.array_equal(two.time, three.time)
    assert np.abs(three["f"] - two["f"]).max() <= 1e-12
    assert np.abs(three["x"] - two["x"]).max() <= 1e-15
    assert two["f"].max() > 0.05 if name != "external_dc" else True


# ---- Co-Simulation in Event Mode

PULSE = dict(amplitude=6.6, frequency=35.0, train_duration=0.3)
WIDTH, T0 = 4e-4, 0.0215        # the table's pulse_width and dead time


def _steps_until(fmu, t_stop, h):
    """Fixed steps of h; in Event Mode at every event the FMU reports. Returns the
    early-return times, the event times and f at the regular communication points."""
    t, early, events, f = 0.0, [], [], []
    k = 0
    while t < t_stop - 1e-12:
        target = (k + 1) * h
        need, _, was_early, reached = fmu.doStep(t, target - t)
        t = reached
        if was_early:
            early.append(t)
        else:
            k += 1
            f.append(fmu.getFloat64([VR["f"]])[0])
        if need:
            events.append(t)
            fmu.enterEventMode()
            fmu.updateDiscreteStates()
            fmu.enterStepMode()
    return early, events, np.array(f)


def _event_mode(unzipped3, early):
    fmu = open_fmu3(unzipped3, "CS", event_mode=True, early_return=early)
    start3(fmu, PULSE)
    fmu.updateDiscreteStates()          # the onset at t = 0, in the Event Mode after initialisation
    fmu.enterStepMode()
    return fmu


def _plain_fmi3(unzipped3, t_stop, h):
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, PULSE)
    return np.array([(fmu.doStep(t, dt), fmu.getFloat64([VR["f"]])[0])[1] for t, dt in steps(t_stop, h)])


def test_event_mode_returns_at_every_pulse_edge_and_changes_no_number(unzipped3):
    h, t_stop = 1e-3, 0.4
    early, events, f = _steps_until(_event_mode(unzipped3, True), t_stop, h)
    onsets = np.arange(11) / 35.0                                 # onsets before 0.3 s
    expected = np.sort(np.concatenate([onsets + WIDTH, onsets + T0, onsets + T0 + WIDTH, onsets[1:]]))
    found = np.array(early)
    for t in expected:                                            # each edge and its delayed twin
        assert np.abs(found - t).min() <= 1e-12 or np.abs(np.arange(1, 401) * h - t).min() <= 1e-12, t
    assert len(early) >= len(expected) - 1     # the threshold crossings add more; a few edges fall on a step
    assert np.array_equal(np.array(events)[np.isin(events, early)], np.array(early))
    assert np.abs(f - _plain_fmi3(unzipped3, t_stop, h)).max() <= 1e-12


def test_event_mode_without_early_return_flags_events_at_communication_points(unzipped3):
    h, t_stop = 1e-3, 0.4
    early, events, f = _steps_until(_event_mode(unzipped3, False), t_stop, h)
    assert early == []
    assert any(abs(t - 0.2) < 1e-12 for t in events)              # the onset 7/35 = 0.2 s is a step's end
    assert all(abs(t - round(t / h) * h) < 1e-12 for t in events)
    assert np.abs(f - _plain_fmi3(unzipped3, t_stop, h)).max() <= 1e-12


def test_a_host_in_event_mode_can_drop_one_pulse(unzipped, unzipped3):
    """At the fourth onset's event the host sets amplitude 0 (and back at the next event):
    the same force as an FMI 2.0 host that puts communication points at that onset."""
    fmu = _event_mode(unzipped3, True)
    t, onset, out = 0.0, 3 / 35.0, []
    grid = list(np.arange(1, 301) * 1e-3)
    while grid:
        need, _, was_early, t = fmu.doStep(t, grid[0] - t)
        if not was_early:
            grid.pop(0)
            out.append(fmu.getFloat64([VR["f"]])[0])
        if need:
            fmu.enterEventMode()
            if abs(t - onset) < 1e-12:
                fmu.setFloat64([VR["amplitude"]], [0.0])
            elif t > onset:
                fmu.setFloat64([VR["amplitude"]], [PULSE["amplitude"]])
            fmu.updateDiscreteStates()
            fmu.enterStepMode()
    two = open_fmu(unzipped, "CS")
    start(two, PULSE)
    points = sorted([*(np.arange(1, 301) * 1e-3), onset, onset + WIDTH])
    t, expected = 0.0, []
    for p in points:
        if abs(t - onset) < 1e-12:
            two.setReal([VR["amplitude"]], [0.0])
        elif abs(t - onset - WIDTH) < 1e-12:
            two.setReal([VR["amplitude"]], [PULSE["amplitude"]])
        two.doStep(t, p - t)
        t = p
        if p not in (onset, onset + WIDTH):
            expected.append(two.getReal([VR["f"]])[0])
    out, expected = np.array(out), np.array(expected)
    assert np.abs(out - expected).max() <= 1e-12
    plain = _plain_fmi3(unzipped3, 0.3, 1e-3)
    assert np.abs(out - plain).max() > 1e-3              # the pulse was dropped: the force differs


def test_model_exchange_events_are_reported_as_in_fmi2(unzipped, unzipped3):
    """The first 60 event updates of the tetanus, jumping from event to event: the same
    restart flags and next event times from fmi3UpdateDiscreteStates as from
    fmi2NewDiscreteStates."""
    two, three = open_fmu(unzipped, "ME"), open_fmu3(unzipped3, "ME")
    start(two, PULSE)
    start3(three, PULSE)
    seen = {"2.0": [], "3.0": []}
    for fmu, key in ((two, "2.0"), (three, "3.0")):
        update = fmu.newDiscreteStates if key == "2.0" else fmu.updateDiscreteStates
        for _ in range(60):
            _, _, nominals, values, defined, t_next = update()
            seen[key].append((bool(values), bool(nominals), bool(defined), t_next))
            fmu.enterContinuousTimeMode()
            fmu.setTime(t_next)
            fmu.enterEventMode()
    assert seen["2.0"] == seen["3.0"]
    assert sum(v for v, *_ in seen["3.0"]) >= 20 and seen["3.0"][0][3] == WIDTH   # restarts; the first pulse's end
