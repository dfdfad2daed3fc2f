"""Named protocols, read from validation/protocols.toml (the one place that defines them)."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve


def project_root() -> Path:
    """The checkout: where validation/ and fmu_src/ live (editable install or cwd)."""
    here = Path(__file__).resolve().parents[3]
    for root in (here, Path.cwd()):
        if (root / "validation" / "protocols.toml").is_file():
            return root
    raise ModelError("cannot find validation/protocols.toml; run from the muscle-fmu checkout")


PROTOCOLS_FILE = "validation/protocols.toml"


@dataclass
class Protocol:
    name: str
    description: str
    stop_time: float
    settings: dict[str, float]
    v_ext: list[tuple[float, float]] = field(default_factory=list)
    length: tuple[list[float], list[float]] | None = None   # knots (t, x_in) with mechanics = 1

    @property
    def imposed(self) -> bool:
        """At an imposed length (mechanics = 1) rather than on the load spring."""
        return self.settings.get("mechanics", 0.0) == 1.0

    def params(self, extra: dict | None = None) -> dict[str, float]:
        """Full checked parameter set: defaults, then the protocol, then `extra`."""
        return resolve({**self.settings, **(extra or {})})


def load_all(path: Path | None = None) -> dict[str, Protocol]:
    path = path or project_root() / PROTOCOLS_FILE
    data = tomllib.loads(Path(path).read_text())
    out = {}
    for name, d in data.items():
        proto = Protocol(name, d.get("description", ""), float(d["stop_time"]),
                         {k: float(v) for k, v in d.get("set", {}).items()},
                         [(float(t), float(v)) for t, v in d.get("v_ext", [])])
        if "length" in d:
            proto.length = ([float(t) for t, _ in d["length"]], [float(x) for _, x in d["length"]])
            if proto.settings.get("mechanics") != 1.0:
                raise ModelError(f"{path}: [{name}] has a length but not mechanics = 1")
        proto.params()   # every protocol must be a valid parameter set
        out[name] = proto
    return out


def load_spring(path: Path | None = None) -> dict[str, Protocol]:
    """The protocols on the paper's load spring (mechanics = 0)."""
    return {n: p for n, p in load_all(path).items() if not p.imposed}


def get(name: str) -> Protocol:
    protos = load_all()
    if name not in protos:
        raise ModelError(f"unknown protocol '{name}'; known: {', '.join(protos)}")
    return protos[name]
