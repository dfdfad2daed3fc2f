"""Parameter sets on disk: SSP parameter values (.ssv, SSP 1.0) and FIT.json.

`.ssv` is the FMI ecosystem's format for handing parameters to an FMU;
fmpy reads (and validates) it with fmpy.ssp.ssd.read_ssv.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

from muscle_fmu.model.equations import ModelError
from muscle_fmu.fmu.model_description import base_unit_attrs
from muscle_fmu.model.params import resolve
from muscle_fmu.model.variables import BY_NAME, SETTABLE

SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"


def ssv_text(parameters: dict[str, float], name: str = "muscle-fmu fit") -> str:
    units = sorted({BY_NAME[n].unit for n in parameters})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}" xmlns:ssc="{SSC_NS}" version="1.0" name={quoteattr(name)}>',
             "  <ssv:Parameters>"]
    for n, v in parameters.items():
        lines.append(f'    <ssv:Parameter name="{n}"><ssv:Real value="{float(v)!r}" unit={quoteattr(BY_NAME[n].unit)}/>'
                     "</ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "  <ssv:Units>"]
    lines += [f"    <ssc:Unit name={quoteattr(u)}><ssc:BaseUnit {base_unit_attrs(u)}/></ssc:Unit>" for u in units]
    lines += ["  </ssv:Units>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def read(path: str | Path) -> dict[str, float]:
    """Parameters from FIT.json ("parameters") or an .ssv file, checked like --set."""
    path = Path(path)
    if not path.exists():
        raise ModelError(f"{path}: no such parameter file")
    if path.suffix == ".ssv":
        from fmpy.ssp.ssd import read_ssv
        try:
            values = {p.name: float(p.value) for p in read_ssv(str(path)).parameters}
        except Exception as e:      # lxml / schema errors: say which file
            raise ModelError(f"{path}: not a valid SSP parameter-values file: {e}") from None
    elif path.suffix == ".json":
        try:
            values = json.loads(path.read_text(encoding="utf-8"))["parameters"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ModelError(f"{path}: expected a JSON object with \"parameters\" ({e})") from None
    else:
        raise ModelError(f"{path}: unknown parameter file type; expected .json or .ssv")
    for n, v in values.items():
        if n not in SETTABLE:
            raise ModelError(f"{path}: unknown parameter '{n}'")
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelError(f"{path}: parameter '{n}' = {v!r} is not a finite number")
    resolve(values)
    return {n: float(v) for n, v in values.items()}


def settings(path: str | Path) -> dict[str, float]:
    """The inputs a fit's runs were given (e.g. the amplitude of a stimulator gate's pulses:
    --set amplitude=6.6), from FIT.json's "settings" (docs/'s summaries: "base"), so that the
    file predicts as it is; {} for an .ssv, which carries parameters only."""
    path = Path(path)
    if path.suffix != ".json":
        return {}
    doc = json.loads(path.read_text(encoding="utf-8")) or {}
    given = doc.get("settings") if isinstance(doc.get("settings"), dict) else doc.get("base") or {}
    parameters = doc.get("parameters") or {}
    out = {n: float(v) for n, v in given.items() if n in SETTABLE and n not in parameters
           and isinstance(v, (int, float)) and math.isfinite(v)}
    resolve({**parameters, **out})
    return out


def ding_parameters(path: str | Path) -> dict[str, float] | None:
    """The Ding 2003 baseline's parameters from FIT.json, where identify fitted it."""
    path = Path(path)
    if path.suffix != ".json":
        return None
    block = (json.loads(path.read_text(encoding="utf-8")) or {}).get("ding2003") or {}
    params = block.get("parameters")
    return {k: float(v) for k, v in params.items()} if isinstance(params, dict) else None


def step_taus(path: str | Path) -> list[tuple[int, float]] | None:
    """(pulses, tau) of each fitted trial whose baseline stepped, from FIT.json (None for an
    .ssv or a fit without one): predict holds an unseen trial's step time constant at these."""
    path = Path(path)
    if path.suffix != ".json":
        return None
    out = []
    for tr in (json.loads(path.read_text(encoding="utf-8")) or {}).get("trials", []):
        b = tr.get("baseline") or {}
        if isinstance(b.get("tau"), (int, float)) and b.get("tau") > 0:
            out.append((int(tr.get("pulses") or 1), float(b["tau"])))
    return out or None
