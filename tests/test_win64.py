"""binaries/win64 (FMI 2.0) and binaries/x86_64-windows (FMI 3.0): cross-compiled with
mingw-w64, only their version's FMI symbols exported, and the same numbers as linux64 when
a C host (tests/harness/cs_driver.c, cs_driver3.c) runs them under wine.
Skipped where mingw-w64 or wine is missing, except with MUSCLE_FMU_REQUIRE_WIN64=1 (CI)."""
import os
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from muscle_fmu.fmu import build
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

MINGW = build.PLATFORMS["win64"].compiler
HARNESS = build.project_root() / "tests" / "harness"
DRIVERS = {"2.0": HARNESS / "cs_driver.c", "3.0": HARNESS / "cs_driver3.c"}
REQUIRED = os.environ.get("MUSCLE_FMU_REQUIRE_WIN64") == "1"


def need(tool: str, package: str):
    if shutil.which(tool) is None:
        if REQUIRED:
            pytest.fail(f"{tool} is required here (MUSCLE_FMU_REQUIRE_WIN64=1): apt-get install {package}")
        pytest.skip(f"{tool} not installed (Debian package {package})")


@pytest.fixture(scope="module")
def win64(fmu_path, fmu3_path, tmp_path_factory):
    """Both FMUs' Windows and Linux libraries and both drivers, in <dir>/2.0 and <dir>/3.0."""
    need(MINGW, "mingw-w64")
    d = tmp_path_factory.mktemp("win64")
    for fmi, fmu, win, linux in (("2.0", fmu_path, "win64", "linux64"),
                                 ("3.0", fmu3_path, "x86_64-windows", "x86_64-linux")):
        (d / fmi).mkdir()
        with zipfile.ZipFile(fmu) as z:
            assert f"binaries/{win}/muscle.dll" in z.namelist()
            (d / fmi / "muscle.dll").write_bytes(z.read(f"binaries/{win}/muscle.dll"))
            (d / fmi / "muscle.so").write_bytes(z.read(f"binaries/{linux}/muscle.so"))
        for compiler, exe, extra in ((MINGW, "cs_driver.exe", []), ("gcc", "cs_driver", ["-ldl"])):
            subprocess.run([compiler, *build.WARNINGS, f"-I{build.fmi_headers()}", f"-I{HARNESS}",
                            "-o", str(d / fmi / exe), str(DRIVERS[fmi]), *extra], check=True)
    return d


def exported(dll) -> set[str]:
    out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True,
                         check=True).stdout
    table = out.split("[Ordinal/Name Pointer] Table")[1].split("\n\n")[0]
    return {line.split()[-1] for line in table.strip().splitlines()}


@pytest.mark.parametrize("fmi,count", [("2.0", 44), ("3.0", 75)])
def test_only_fmi_symbols_are_exported_from_the_dll(win64, fmi, count):
    v = fmi[0]
    header = (build.fmi_headers() / f"fmi{v}Functions.h").read_text()
    declared = {w.split()[-1].rstrip(";") for w in header.splitlines() if w.strip().startswith(f"FMI{v}_Export")}
    assert exported(win64 / fmi / "muscle.dll") == declared and len(declared) == count


def run_driver(cmd, guid, settings, step, stop):
    args = [*cmd, guid, str(VR["f"]), repr(step), repr(stop), *[f"{VR[k]}={v!r}" for k, v in settings.items()]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "WINEDEBUG": "-all"})
    assert done.returncode == 0, done.stderr
    return np.loadtxt(done.stdout.splitlines())


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize("name", ["tetanus", "incomplete_tetanus"])
def test_win64_under_wine_agrees_with_linux64(win64, unzipped, name, fmi):
    need("wine", "wine64")
    from fmpy import read_model_description
    guid = read_model_description(str(unzipped)).guid      # one GUID (instantiation token) for both FMUs
    p = load_all()[name]
    d = win64 / fmi
    linux = run_driver([str(d / "cs_driver"), str(d / "muscle.so")], guid, p.settings, 1e-4, p.stop_time)
    win = run_driver(["wine", str(d / "cs_driver.exe"), str(d / "muscle.dll")], guid, p.settings, 1e-4,
                     p.stop_time)
    assert len(win) == len(linux) == 6000
    assert np.abs(win[:, 1] - linux[:, 1]).max() <= 1e-9
    assert linux[:, 1].max() > (0.7 if name == "tetanus" else 0.4)   # it did contract


def test_build_without_the_cross_compiler_says_so(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(build.PLATFORMS, "win64", build.Platform("win64", "no-such-mingw-gcc", ".dll", ()))
    out = build.build(tmp_path / "m.fmu")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-mingw-gcc not found" in err[0] and "binaries/win64" in err[0]
    names = zipfile.ZipFile(out).namelist()
    assert "binaries/linux64/muscle.so" in names and not any("win64" in n for n in names)
    with pytest.raises(build.ModelError, match="compiler no-such-mingw-gcc not found"):
        build.build(tmp_path / "w.fmu", ["win64"])
