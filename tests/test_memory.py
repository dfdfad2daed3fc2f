"""The C harnesses (tests/harness/harness.c for FMI 2.0, harness3.c for FMI 3.0): 100 life
cycles each natively and with ASan/UBSan, 10 under valgrind."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from muscle_fmu.fmu import build

ROOT = Path(__file__).resolve().parents[1]
HARNESS = {"2.0": ROOT / "tests" / "harness" / "harness.c", "3.0": ROOT / "tests" / "harness" / "harness3.c"}
LIBRARY = {"2.0": ROOT / "build" / "gen" / "linux64" / "muscle.so",        # the libraries inside the FMUs
           "3.0": ROOT / "build" / "gen" / "fmi3" / "x86_64-linux" / "muscle.so"}
CYCLES = "100"
VALGRIND_CYCLES = "10"      # each cycle runs every path; valgrind is ~50x slower (CI time)
VERSIONS = pytest.mark.parametrize("fmi", ["2.0", "3.0"])


def compile_harness(fmi: str, out: Path, sources, flags=()):
    cmd = ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", *flags,
           f"-I{ROOT / 'fmu_src'}", f"-I{ROOT / 'build' / 'gen'}", f"-I{build.fmi_headers()}",
           "-o", str(out), str(HARNESS[fmi]), *map(str, sources), "-lm"]
    subprocess.run(cmd, check=True)
    return out


@pytest.fixture(scope="module")
def harnesses(fmu_path, tmp_path_factory):
    d = tmp_path_factory.mktemp("harness")
    return {fmi: compile_harness(fmi, d / f"harness{fmi[0]}", [lib], [f"-Wl,-rpath,{lib.parent}"])
            for fmi, lib in LIBRARY.items()}


def run(cmd, env=None):
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{cmd[-1]} cycles, 0 failures" in done.stdout
    return done


@VERSIONS
def test_harness_native(harnesses, fmi):
    run([str(harnesses[fmi]), CYCLES])


@VERSIONS
def test_harness_under_valgrind(harnesses, fmi):
    if not shutil.which("valgrind"):
        if os.environ.get("MUSCLE_FMU_REQUIRE_VALGRIND"):
            pytest.fail("valgrind is required here (.ci/run installs it) but was not found")
        pytest.skip("valgrind not installed (CI installs it)")
    done = run(["valgrind", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=all",
                "--show-leak-kinds=all", str(harnesses[fmi]), VALGRIND_CYCLES])
    assert "ERROR SUMMARY: 0 errors" in done.stderr
    assert "definitely lost" not in done.stderr or "definitely lost: 0 bytes" in done.stderr


@VERSIONS
def test_harness_with_address_and_undefined_sanitizers(fmu_path, tmp_path, fmi):
    sources = build.sources(ROOT / "fmu_src", fmi)
    exe = compile_harness(fmi, tmp_path / "harness_asan", [f for f in sources if f.suffix == ".c"],
                          ["-O1", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                           "-fno-sanitize-recover=all"])
    done = run([str(exe), CYCLES], env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                                        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
    assert "runtime error" not in done.stderr and "Sanitizer" not in done.stderr
