"""Builds the FMU into the package, so `pip install .` needs no C compiler afterwards:
build_py runs `muscle-fmu build` into muscle_fmu/data/ (muscle.fmu and, beside it, the
batch library that fits and sweeps use). Everything else is in pyproject.toml."""
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py


class BuildWithFMU(build_py):
    def run(self):
        super().run()
        if self.editable_mode:          # an editable install uses the checkout's build/muscle.fmu
            return
        sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))
        from muscle_fmu.fmu.build import build
        out = Path(self.build_lib) / "muscle_fmu" / "data" / "muscle.fmu"
        out.parent.mkdir(parents=True, exist_ok=True)
        build(out)


class BinaryDistribution(Distribution):
    """The wheel carries compiled binaries: tag it for the platform, not as pure Python."""
    def has_ext_modules(self):
        return True


setup(cmdclass={"build_py": BuildWithFMU}, distclass=BinaryDistribution)
