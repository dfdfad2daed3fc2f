"""Where the FMU is: the one `pip install` ships inside the package, or, in a checkout,
build/muscle.fmu (built on first use)."""
from __future__ import annotations

from pathlib import Path

from muscle_fmu.model.equations import ModelError

PACKAGED = Path(__file__).resolve().parents[1] / "data" / "muscle.fmu"


def fmu_path() -> Path:
    if PACKAGED.is_file():
        return PACKAGED
    try:
        from muscle_fmu.fmu.build import build
        return build()
    except ModelError as e:
        raise ModelError(f"no packaged FMU at {PACKAGED}, and building one failed: {e}") from None
