"""What the choices of an optional stage share (fit/activation.py, fit/buffer.py): the fit with
the stage, which may fail, and the result kept, with both fits' time and runs."""
from __future__ import annotations

from typing import Callable

from muscle_fmu.model.equations import ModelError


def refined(fit: Callable, trials, library: bytes, config, off, choice, attr: str, error: str = "error"):
    """fit(trials, library, config), or None where it fails: then the error is in the choice
    (as its `error`) and the choice on `off` (as its `attr`)."""
    try:
        return fit(trials, library, config)
    except ModelError as e:
        setattr(choice, error, str(e))
        setattr(off, attr, choice)
        return None


def settle(off, on, choice, keep: bool, attr: str, carried=(), chosen: str = "chosen"):
    """`on` where the stage is kept (with off's `carried` results: the choices made without the
    stage), else `off`; with both fits' time and runs, and the choice as its `attr` (on | off in
    its field `chosen`)."""
    setattr(choice, chosen, "on" if keep else "off")
    result = on if keep else off
    result.seconds, result.model_runs = off.seconds + on.seconds, off.model_runs + on.model_runs
    setattr(result, attr, choice)
    if keep:
        for name in carried:
            setattr(result, name, getattr(off, name))
    return result
