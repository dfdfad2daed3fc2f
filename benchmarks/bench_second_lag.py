"""What the activation's second lag (docs/model.md, section 7a) costs a run: bench_buffer.py's runs
(the batch library on a rat SSC and ISOM trial with the parameters of GMe2's committed fit, and
fmpy's CVode in Model Exchange over 3 s of the paper's tetanus and its rest) with one lag and
with two, without and with the buffer (the buffer and lags of the two-lag recipe's fit on GMe2,
docs/identification.md "With the second lag").
Run: .venv/bin/python benchmarks/bench_second_lag.py   (MUSCLE_FMU_RAT_GM_DIR: the rat recordings)
Measured (2-core machine, alone), one lag against two: SSC 26.3 / 29.1 ms per run without the buffer,
31.0 / 32.6 ms with it; ISOM 3.9 / 5.0 and 6.6 / 6.9 ms; ME 0.84 / 0.90 s."""
import bench_buffer

BUFFER = {"k_buf": 76.0, "Ca_buf": 62.9, "tau_buf": 0.156}
ONE, TWO = {"tau_act": 0.0116}, {"tau_act": 0.0116, "tau_act2": 0.012}
CASES = {"no buffer, one lag": {"k_buf": 0.0, **ONE}, "no buffer, two lags": {"k_buf": 0.0, **TWO},
         "buffer, one lag": {**BUFFER, **ONE}, "buffer, two lags": {**BUFFER, **TWO}}

if __name__ == "__main__":
    bench_buffer.main(CASES, {"one lag": ONE, "two lags": TWO})
