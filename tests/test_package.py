"""`pip install .` ships a built FMU: the wheel carries muscle_fmu/data/muscle.fmu, and
`muscle-fmu path` of the installed package points at it, so users need no C compiler."""
import subprocess
import sys
import zipfile

import fmpy
from fmpy.validation import validate_fmu

from muscle_fmu.fmu.build import project_root


def test_wheel_ships_a_working_fmu(tmp_path):
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(project_root()), "--no-deps",
                    "--no-build-isolation", "-q", "-w", str(wheels)], check=True, timeout=300)
    (wheel,) = wheels.glob("muscle_fmu-*.whl")
    assert not wheel.name.endswith("-none-any.whl")          # tagged for its binaries
    names = zipfile.ZipFile(wheel).namelist()
    assert "muscle_fmu/data/muscle.fmu" in names and "muscle_fmu/fmu/model.png" in names
    assert "muscle_fmu/data/muscle_fmi3.fmu" in names
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, timeout=300)
    # run from outside the checkout, with the installed copy first on the path
    code = f"import sys; sys.path.insert(0, {str(site)!r}); from muscle_fmu.cli import main; main(['path'])"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    fmu = done.stdout.strip()
    assert fmu == str(site / "muscle_fmu" / "data" / "muscle.fmu")
    assert "binaries/linux64/muscle.so" in zipfile.ZipFile(fmu).namelist()
    assert validate_fmu(fmu) == []
    result = fmpy.simulate_fmu(fmu, fmi_type="CoSimulation", output_interval=1e-3, output=["f"])
    assert 0.70 < result["f"].max() < 0.704                    # the default tetanus
