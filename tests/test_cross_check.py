"""muscle-fmu cross-check DIR: the FMI Cross-Check layout for this exporting tool, with
fmpy's own results: fmpy's validate_repo finds no problem in the FMI 2.0 tree, and the FMI
3.0 tree (which the rules and validate_repo do not cover) has the same files and passes."""
import numpy as np
import pytest
from fmpy.cross_check.validate_vendor_repo import validate_repo

from muscle_fmu import __version__, cli
from muscle_fmu.fmu import cross_check
from muscle_fmu.model import reference


@pytest.fixture(scope="module")
def repo(fmu_path, fmu3_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("xc")
    return out, cross_check.write(out, fmu_path, fmu3_path, platforms=("linux64", "x86_64-linux"))


@pytest.mark.parametrize("version,platform", [("2.0", "linux64"), ("3.0", "x86_64-linux")])
def test_the_tree_is_as_the_rules_ask_and_validates(repo, version, platform):
    out, checked = repo
    for kind in ("cs", "me"):
        for m in cross_check.MODELS:
            d = out / "fmus" / version / kind / platform / "muscle-fmu" / __version__ / m.name
            want = {f"{m.name}.fmu", f"{m.name}_ref.csv", f"{m.name}_ref.opt", "ReadMe.md"}
            if m.inputs or m.f_load_steps:
                want.add(f"{m.name}_in.csv")
            assert {p.name for p in d.iterdir()} == want
            assert checked[(version, kind, m.name)] is None, (kind, m.name, checked[(version, kind, m.name)])
    fmus, results, problems = validate_repo(str(out))     # fmpy 0.3: (FMU count, result count, problems)
    assert (fmus, results, problems) == (12, 12, [])      # it counts the 3.0 folders, checks 2.0 only
    assert cross_check.check_fmi3_tree(out) == []         # its per-folder checks on the 3.0 tree
    assert len(list((out / "results" / version).rglob("passed"))) == 6


def test_the_load_steps_reach_the_reference_and_the_fmu(repo):
    """The reference under f_load steps: the plain tetanus before the first step, the load
    spring's stretch at the end, and fmpy's Co-Simulation result within 1e-4 N of it away
    from the steps."""
    out, _ = repo
    d = out / "fmus" / "2.0" / "cs" / "linux64" / "muscle-fmu" / __version__ / "load_steps"
    ref = np.genfromtxt(d / "load_steps_ref.csv", delimiter=",", names=True)
    plain = reference.simulate({}, cross_check.STOP, cross_check.OUT_DT)
    # before the first step: the plain reference, up to the file's 12 digits and the integrator
    # restarting at the step's breakpoint
    assert np.abs(ref["f"][ref["time"] < 0.15] - plain["f"][plain.time < 0.15]).max() <= 1e-11
    # at the end the muscle has relaxed back to its own force (f as without the load) and the
    # load spring (k_l = 100 N/m) takes the 0.1 N: x moves by -0.1 / k_l (measured within 8e-7 m)
    assert abs(ref["f"][-1] - plain["f"][-1]) <= 1e-3
    assert abs(ref["x"][-1] - plain["x"][-1] + 0.1 / 100.0) <= 5e-5
    res = np.genfromtxt(next((out / "results" / "2.0" / "cs").rglob("load_steps_out.csv")), delimiter=",",
                        names=True)
    away = np.all([np.abs(res["time"] - t) > 2e-3 for t in (0.15, 0.45)], axis=0)
    assert np.abs(res["f"][away] - ref["f"][away]).max() <= 1e-4


def test_cross_check_command(fmu_path, fmu3_path, tmp_path, capsys):
    assert cli.main(["cross-check", str(tmp_path / "xc"), "--fmu", str(fmu_path), "--fmu3", str(fmu3_path)]) == 0
    text = capsys.readouterr().out
    assert "trees): 0 problem(s)" in text and "FMI 3.0 tree: 0 problem(s)" in text
    assert text.count(": passed") == 12
