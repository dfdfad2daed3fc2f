"""What the slow calcium buffer (docs/model.md, section 10a) costs a run: bench_buffer.py's runs
(the batch library on a rat SSC and ISOM trial with the parameters of GMe2's committed fit, and
fmpy's CVode in Model Exchange over 3 s of the paper's tetanus and its rest) with the buffer alone
and with the slow buffer beside it (on the rat: k_buf2 50 1/s, Ca_buf2 200 mol/L, tau_buf2 1 s; on
the paper's tetanus slow_buffer_tetanus's 20 1/s, 5 mol/L, 2 s), and the slow buffer alone.
Run: .venv/bin/python benchmarks/bench_slow_buffer.py   (MUSCLE_FMU_RAT_GM_DIR: the rat recordings)
Measured: see docs/identification.md, "The slow buffer"."""
import bench_buffer

SLOW = {"k_buf2": 50.0, "Ca_buf2": 200.0, "tau_buf2": 1.0}
CASES = {"buffer": bench_buffer.BUFFER, "buffer and slow buffer": {**bench_buffer.BUFFER, **SLOW},
         "slow buffer alone": {"k_buf": 0.0, **SLOW}}

ME_BUFFER = bench_buffer.ME_OFF_ON["buffer on"]       # the paper's tetanus: the slow one of slow_buffer_tetanus
ME_CASES = {"buffer": ME_BUFFER, "buffer and slow buffer": {**ME_BUFFER, "k_buf2": 20.0, "Ca_buf2": 5.0, "tau_buf2": 2.0}}

if __name__ == "__main__":
    bench_buffer.main(CASES, ME_CASES)
