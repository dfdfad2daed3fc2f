"""build/muscle.fmu: contents, model description, exports, GUID, rebuild from sources."""
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_util import rebuilt_with_fmpy
from muscle_fmu.fmu import build, codegen, model_description
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.variables import STATE_NAMES, VARIABLES

ROOT = Path(__file__).resolve().parents[1]


def test_archive_layout(fmu_path):
    names = set(zipfile.ZipFile(fmu_path).namelist())
    assert {"modelDescription.xml", "binaries/linux64/muscle.so", "documentation/index.html"} <= names
    c_files = {f"sources/{p.name}" for p in build.sources(ROOT / "fmu_src", "2.0")}
    assert "sources/fmi3.c" not in names and "sources/instance.c" in c_files
    assert c_files | {"sources/guid.h", "model.png"} <= names
    assert not any("batch" in n for n in names)            # the batch entry is not part of the FMU


def test_fmpy_validate_finds_no_problem(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_model_description_matches_the_table(fmu_path):
    md = read_model_description(str(fmu_path))
    assert md.fmiVersion == "2.0"
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "muscle"
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate and not cs.needsExecutionTool
    assert md.numberOfEventIndicators == 1         # the stretch switch; the release switch is a time event
    assert (md.defaultExperiment.startTime, md.defaultExperiment.stopTime) == ("0", "0.6")
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in VARIABLES]
    for var in VARIABLES:
        v = by_name[var.name]
        assert v.description == var.description and v.unit == var.unit
        if var.start is not None:
            assert float(v.start) == var.start
    assert STATE_NAMES == ["x_ce_rel", "fd"]        # charge and calcium are closed-form
    assert md.numberOfContinuousStates == 2 and float(by_name["x_ce_rel"].nominal) == 1e-3
    assert float(by_name["fd"].nominal) == 0.1
    units = {u.name: u for u in md.unitDefinitions}
    assert {v.unit for v in VARIABLES} <= set(units)
    ohm = units["Ohm"].baseUnit
    assert (ohm.kg, ohm.m, ohm.s, ohm.A) == (1, 2, -3, -2)
    assert units["mol/L"].baseUnit.factor == 1000.0
    assert [u.variable.name for u in md.outputs] == ["f", "x", "v", "i", "q_c", "Ca", "Ca_act", "f_ce", "sr", "fc", "buf"]
    assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in STATE_NAMES]
    assert {u.variable.name for u in md.initialUnknowns} == {"f", "x", "v", "i", "q_c", "Ca", "Ca_act", "f_ce", "sr", "fc", "buf",
                                                             "x_ce_rel", "der(x_ce_rel)", "fd", "der(fd)"}
    fixed = {v.name for v in md.modelVariables if v.variability == "tunable"}
    assert fixed == {"k_l", "pulse_width", "train_start", "train_duration"}


def test_only_fmi2_symbols_are_exported(fmu_path, tmp_path):
    lib = tmp_path / "muscle.so"
    lib.write_bytes(zipfile.ZipFile(fmu_path).read("binaries/linux64/muscle.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.split()[1] in "TDBR"]
    header = (build.fmi_headers() / "fmi2Functions.h").read_text()
    declared = {w.split()[-1].rstrip(";") for w in header.splitlines() if w.strip().startswith("FMI2_Export")}
    assert set(symbols) == declared and len(declared) == 44


def test_generated_c_files_are_fresh():
    for name, text in codegen.generated().items():
        assert (ROOT / "fmu_src" / name).read_text() == text, f"run muscle-fmu build to refresh {name}"


def test_guid_changes_with_any_source(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "fmu_src", src)
    before = build.guid_for(build.sources(src))
    model_c = src / "model.c"
    model_c.write_text(model_c.read_text() + "\n/* changed */\n")
    assert build.guid_for(build.sources(src)) != before
    assert build.guid_for(build.sources(ROOT / "fmu_src")) == before


def test_second_build_does_not_recompile(fmu_path):
    lib = ROOT / "build" / "gen" / "linux64" / "muscle.so"
    stamp = lib.stat().st_mtime_ns
    build.build()
    assert lib.stat().st_mtime_ns == stamp


def test_fmpy_compile_rebuilds_a_working_binary_from_sources(fmu_path, tmp_path):
    unzipped = rebuilt_with_fmpy(fmu_path, tmp_path)
    assert (unzipped / "binaries" / "linux64" / "muscle.so").exists()
    rebuilt = simulate_fmu(unzipped, {}, 0.6, "CoSimulation", 1e-3)
    original = simulate_fmu(fmu_path, {}, 0.6, "CoSimulation", 1e-3)
    assert rebuilt["f"].max() == pytest.approx(0.70, abs=0.01)
    assert np.abs(rebuilt["f"] - original["f"]).max() < 1e-9


def test_documentation_holds_equations_and_table(fmu_path):
    """documentation/index.html as an FMU browser shows it, offline: the model description
    rendered (headings, the equations typeset, no raw Markdown), every image
    shipped beside it, no link or path that leaves the FMU, one table row per variable.
    (In a real browser: test_documentation_browser.py.)"""
    from html.parser import HTMLParser

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.images, self.links, self.rows, self.in_table = [], [], 0, False

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "img":
                self.images.append(a["src"])
            elif tag == "a":
                self.links.append(a.get("href", ""))
            elif tag == "table" and a.get("id") == "variables":
                self.in_table = True
            elif tag == "tr" and self.in_table:
                self.rows += 1

        def handle_endtag(self, tag):
            if tag == "table":
                self.in_table = False

    z = zipfile.ZipFile(fmu_path)
    page = z.read("documentation/index.html").decode()
    parsed = Page()
    parsed.feed(page)
    assert ("d<i>Ca</i>/d<i>t</i> = <i>a</i><sub>c1</sub> (<i>q</i>′ − <i>q</i><sub>th</sub>) ζ<sub>q</sub> − "
            "<i>k</i><sub>rec</sub> <i>Ca</i>") in page                  # eq. (4), typeset
    assert page.count("<table class='equations'>") == 17 and "<pre>" not in page   # sections 1-10 (5b: the second threshold, 7a: the second lag, 10a: the slow buffer)
    assert "<h2>1. Electrical stage (eqs. 1-2)</h2>" in page and "![" not in page and "](" not in page
    assert parsed.rows == len(VARIABLES) + 1                     # the header and one per variable
    assert parsed.images and all(f"documentation/{src}" in z.namelist() for src in parsed.images)
    assert all(h.startswith("#") for h in parsed.links) and "../" not in page and "http" not in page
    for var in VARIABLES:
        assert f"<td>{var.name}</td>" in page


def test_model_description_source_list_is_complete():
    md = model_description.text("{x}", ["a.c"])
    assert md.count('<File name="a.c"/>') == 2


def test_logging_categories_are_declared(fmu_path):
    md = read_model_description(str(fmu_path))
    assert [c.name for c in md.logCategories] == ["logEvents", "logStatusWarning", "logStatusError", "logAll"]
