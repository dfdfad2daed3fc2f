"""Regression baseline of the FMU before the fatigue extension (commit 7764891)."""
import numpy as np
from muscle_fmu.model import protocols
from muscle_fmu.fmu.run import simulate_fmu
out = {}
for name, p in protocols.load_all().items():
    for mode in ("CoSimulation", "ModelExchange"):
        tr = simulate_fmu("build/muscle.fmu", p.settings, p.stop_time, mode=mode, step=1e-4,
                          v_ext_steps=p.v_ext)
        out[f"{name}/{mode}/time"] = tr["time"][::10]
        out[f"{name}/{mode}/f"] = tr["f"][::10]
        out[f"{name}/{mode}/Ca"] = tr["Ca"][::10]
np.savez_compressed("tests/data/fmu_before_fatigue.npz", **out)
