"""binaries/win64: cross-compiled with mingw-w64, only the fmi2 symbols exported, and the
same numbers as linux64 when a C host (tests/harness/cs_driver.c) runs it under wine.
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
DRIVER = build.project_root() / "tests" / "harness" / "cs_driver.c"
REQUIRED = os.environ.get("MUSCLE_FMU_REQUIRE_WIN64") == "1"


def need(tool: str, package: str):
    if shutil.which(tool) is None:
        if REQUIRED:
            pytest.fail(f"{tool} is required here (MUSCLE_FMU_REQUIRE_WIN64=1): apt-get install {package}")
        pytest.skip(f"{tool} not installed (Debian package {package})")


@pytest.fixture(scope="module")
def win64(fmu_path, tmp_path_factory):
    need(MINGW, "mingw-w64")
    d = tmp_path_factory.mktemp("win64")
    with zipfile.ZipFile(fmu_path) as z:
        assert "binaries/win64/muscle.dll" in z.namelist()
        (d / "muscle.dll").write_bytes(z.read("binaries/win64/muscle.dll"))
        (d / "muscle.so").write_bytes(z.read("binaries/linux64/muscle.so"))
    for compiler, exe, extra in ((MINGW, "cs_driver.exe", []), ("gcc", "cs_driver", ["-ldl"])):
        subprocess.run([compiler, *build.WARNINGS, f"-I{build.fmi_headers()}", "-o", str(d / exe), str(DRIVER),
                        *extra], check=True)
    return d


def exported(dll) -> set[str]:
    out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True,
                         check=True).stdout
    table = out.split("[Ordinal/Name Pointer] Table")[1].split("\n\n")[0]
    return {line.split()[-1] for line in table.strip().splitlines()}


def test_only_fmi2_symbols_are_exported_from_the_dll(win64):
    header = (build.fmi_headers() / "fmi2Functions.h").read_text()
    declared = {w.split()[-1].rstrip(";") for w in header.splitlines() if w.strip().startswith("FMI2_Export")}
    assert exported(win64 / "muscle.dll") == declared and len(declared) == 44


def run_driver(cmd, guid, settings, step, stop):
    args = [*cmd, guid, str(VR["f"]), repr(step), repr(stop), *[f"{VR[k]}={v!r}" for k, v in settings.items()]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "WINEDEBUG": "-all"})
    assert done.returncode == 0, done.stderr
    return np.loadtxt(done.stdout.splitlines())


@pytest.mark.parametrize("name", ["tetanus", "incomplete_tetanus"])
def test_win64_under_wine_agrees_with_linux64(win64, unzipped, name):
    need("wine", "wine64")
    from fmpy import read_model_description
    guid = read_model_description(str(unzipped)).guid
    p = load_all()[name]
    linux = run_driver([str(win64 / "cs_driver"), str(win64 / "muscle.so")], guid, p.settings, 1e-4, p.stop_time)
    win = run_driver(["wine", str(win64 / "cs_driver.exe"), str(win64 / "muscle.dll")], guid, p.settings, 1e-4,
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
