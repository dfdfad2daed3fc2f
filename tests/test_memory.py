"""The C harness (tests/harness/harness.c): 100 life cycles under valgrind and ASan/UBSan."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from muscle_fmu.fmu.build import fmi_headers

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "tests" / "harness" / "harness.c"
CYCLES = "100"


def compile_harness(out: Path, sources, flags=()):
    cmd = ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", *flags,
           f"-I{ROOT / 'fmu_src'}", f"-I{ROOT / 'build' / 'gen'}", f"-I{fmi_headers()}",
           "-o", str(out), str(HARNESS), *map(str, sources), "-lm"]
    subprocess.run(cmd, check=True)
    return out


@pytest.fixture(scope="module")
def harness(fmu_path, tmp_path_factory):
    lib = ROOT / "build" / "gen" / "linux64" / "muscle.so"   # the library inside build/muscle.fmu
    d = tmp_path_factory.mktemp("harness")
    return compile_harness(d / "harness", [lib], [f"-Wl,-rpath,{lib.parent}"])


def run(cmd, env=None):
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{CYCLES} cycles, 0 failures" in done.stdout
    return done


def test_harness_native(harness):
    run([str(harness), CYCLES])


def test_harness_under_valgrind(harness):
    if not shutil.which("valgrind"):
        if os.environ.get("MUSCLE_FMU_REQUIRE_VALGRIND"):
            pytest.fail("valgrind is required here (.ci/run installs it) but was not found")
        pytest.skip("valgrind not installed (CI installs it)")
    done = run(["valgrind", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=all",
                "--show-leak-kinds=all", str(harness), CYCLES])
    assert "ERROR SUMMARY: 0 errors" in done.stderr
    assert "definitely lost" not in done.stderr or "definitely lost: 0 bytes" in done.stderr


def test_harness_with_address_and_undefined_sanitizers(fmu_path, tmp_path):
    exe = compile_harness(tmp_path / "harness_asan", sorted((ROOT / "fmu_src").glob("*.c")),
                          ["-O1", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                           "-fno-sanitize-recover=all"])
    done = run([str(exe), CYCLES], env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                                        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
    assert "runtime error" not in done.stderr and "Sanitizer" not in done.stderr
