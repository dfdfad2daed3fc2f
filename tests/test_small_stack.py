"""A host may call the FMU from a thread with a small stack (musl's threads have 128 KiB by
default; real-time and embedded hosts often less). The core keeps what a calcium piece remembers
of its panels (some 55 KB) in the model, not on the stack: in a thread of 64 KiB a co-simulation
and a Model Exchange run with a stiff buffer give the numbers they give in a thread of 8 MiB.
Each run is a child process, so a stack overflow fails the test instead of the test run."""
import json
import subprocess
import sys

CHILD = r"""
import json, sys, threading
from fmpy import read_model_description, extract, simulate_fmu
from fmpy.fmi2 import FMU2Slave
path, path3, kb = sys.argv[1], sys.argv[2], int(sys.argv[3])
STIFF = {"k_buf": 5e4, "Ca_buf": 1.4, "tau_buf": 8e-4, "frequency": 50.0}
out = {}

def cosim():
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="small")
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([refs[n] for n in STIFF], list(STIFF.values()))
    fmu.exitInitializationMode()
    f = []
    for k in range(300):
        fmu.doStep(k * 1e-3, 1e-3)
        f.append(fmu.getReal([refs["f"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    return f

def run():
    out["cs"] = cosim()
    r = simulate_fmu(path3, fmi_type="ModelExchange", stop_time=0.3, output_interval=1e-3, start_values=STIFF,
                     relative_tolerance=1e-6)
    out["me"] = [float(v) for v in r["f"]]

threading.stack_size(kb * 1024)
t = threading.Thread(target=run)
t.start()
t.join()
print(json.dumps(out))
"""


def _child(fmu_path, fmu3_path, kib: int) -> dict:
    done = subprocess.run([sys.executable, "-c", CHILD, str(fmu_path), str(fmu3_path), str(kib)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"a thread of {kib} KiB: exit status {done.returncode}\n{done.stderr[-2000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_small_stack_gives_the_same_numbers(fmu_path, fmu3_path):
    small, large = _child(fmu_path, fmu3_path, 64), _child(fmu_path, fmu3_path, 8192)
    for mode in ("cs", "me"):
        assert len(small[mode]) == len(large[mode]) > 250
        assert small[mode] == large[mode], mode            # bit for bit
        assert max(large[mode]) > 0.5                       # the twitches happened (peak 0.70 N)
