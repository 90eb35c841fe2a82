"""Speed against accuracy of the validation experiments' knobs (prints a table).

Stability ramp on the frictionless Phantom (td = 5 ms, where the exact answer
is Inequality 21): bisection tolerance and analysed record length against the
error of the measured K_max and the wall time. Malicious-touch onset in the
Fig. 21 setting (exact answer: (52)): the primed user's initial offset and
the analysis window against the onset error and the wall time.

    PYTHONPATH=python:build/NAME/python python tests/bench/bench_validation_experiments.py
"""

from __future__ import annotations

import time

from hapticrig.analysis.quantization import malicious_k_max
from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import (
    MaliciousTouchOptions,
    PrimedUser,
    StabilityRampOptions,
    device_model,
    find_malicious_onset,
    measure_uncoupled_k_max,
)

STAB = "sim://phantom?td=0.005&c=0"
CONFIGS = ((0.0, 30.0, 1), (0.5, 30.0, 2), (1.0, 20.0, 3))
FIG21 = "sim://phantom?delta=1.5e-3"


def bench_stability() -> None:
    model = device_model(STAB)
    exact = {cfg: uncoupled_k_max(model, *cfg) for cfg in CONFIGS}
    print("stability ramp, c = 0 (3 configurations): worst |K_max/(21) - 1| and time")
    print(f"{'rel_tol':>8s} {'periods':>8s} {'worst err':>10s} {'trials':>7s} {'time [s]':>9s}")
    for periods in (10.0, 30.0):
        for tol in (1e-2, 3e-3, 1e-3, 3e-4):
            opts = StabilityRampOptions(rel_tol=tol, duration_periods=periods)
            t0 = time.perf_counter()
            worst, trials = 0.0, 0
            for cfg in CONFIGS:
                r = measure_uncoupled_k_max(STAB, *cfg, opts)
                worst = max(worst, abs(r.measured_K_max / exact[cfg] - 1.0))
                trials += len(r.trials)
            dt = time.perf_counter() - t0
            print(f"{tol:8.0e} {periods:8.0f} {worst:10.2e} {trials:7d} {dt:9.3f}")


def bench_malicious() -> None:
    model = device_model(FIG21)
    B, f0, n = 0.2, 30.0, 1
    exact = malicious_k_max(model, B, f0, n)
    print("\nprimed malicious onset, B = 0.2: |onset/(52) - 1| and time")
    print(f"{'offset um':>9s} {'analyse s':>9s} {'error':>9s} {'trials':>7s} {'time [s]':>9s}")
    for offset in (0.5e-6, 1e-6, 4e-6):
        for analyse in (1.0, 2.0, 4.0):
            t0 = time.perf_counter()
            r = find_malicious_onset(
                FIG21,
                B,
                f0,
                n,
                PrimedUser(offset_m=offset),
                MaliciousTouchOptions(analyse_s=analyse),
            )
            dt = time.perf_counter() - t0
            err = abs(r.onset_K / exact - 1.0)
            print(f"{offset * 1e6:9.1f} {analyse:9.1f} {err:9.2e} {len(r.trials):7d} {dt:9.3f}")


if __name__ == "__main__":
    bench_stability()
    bench_malicious()
