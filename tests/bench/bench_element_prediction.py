"""Predicted against measured uncoupled K_max on devices with plant elements (prints a table).

For each simulated device (a structural mode, an amplifier lag, both; c = 0 so the
linear boundary of Inequality 21 is the exact answer) and four (B, f0, n): the
stability ramp's measured K_max on sim://, the prediction from the true model's
elements (the general G(z)), and the rigid model's (same m, b, T, td), with their
errors and the analysis time per prediction. The ramp runs twice: with its
default record (30 boundary periods) and with 800 periods: a lightly damped mode
that goes unstable grows slowly (|z| = 1.0005 per sample at 1.09 K_max on the
60 Hz, zeta 0.02 device) and the short record cannot see it. "trip": a long trial
ran into the loop's position-jump safety stop (RuntimeError from the ramp), so the
long record has no value there.

    PYTHONPATH=python:build/NAME/python python tests/bench/bench_element_prediction.py
"""

from __future__ import annotations

import time

import hapticrig as hr
from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import StabilityRampOptions, device_model, measure_uncoupled_k_max

DEVICES = (
    "sim://phantom?mode_f_hz=80&mode_zeta=0.05&mode_mass_ratio=0.3&c=0",
    "sim://phantom?mode_f_hz=60&mode_zeta=0.02&mode_mass_ratio=0.5&c=0&td=0.001",
    "sim://phantom?amp_bw_hz=300&c=0",
    "sim://phantom?mode_f_hz=120&mode_zeta=0.1&mode_mass_ratio=0.2&amp_bw_hz=500&c=0&td=0.001",
)
SETTINGS = ((2.0, 50.0, 2), (5.0, 30.0, 2), (1.0, 200.0, 3), (0.5, 100.0, 1))


def _rigid(model) -> hr.DeviceModel:
    return hr.DeviceModel(
        m=model.m, b=model.b, c=model.c, delta=model.delta, T=model.T, td=model.td
    )


LONG = StabilityRampOptions(duration_periods=800.0)


def _measure(uri: str, B: float, f0: float, n: int, options) -> tuple[float | None, float]:
    t0 = time.perf_counter()
    try:
        k: float | None = measure_uncoupled_k_max(uri, B, f0, n, options).measured_K_max
    except RuntimeError:
        k = None
    return k, time.perf_counter() - t0


def main() -> None:
    print(
        f"{'B':>5} {'f0':>6} {'n':>2} {'elements':>10} {'rigid':>10} {'t_pred ms':>9} | "
        f"{'meas(30)':>10} {'el err %':>8} {'rig err %':>9} {'t s':>5} | "
        f"{'meas(800)':>10} {'el err %':>8} {'rig err %':>9} {'t s':>5}"
    )
    for uri in DEVICES:
        model = device_model(uri)
        rigid = _rigid(model)
        print(uri)
        for B, f0, n in SETTINGS:
            t0 = time.perf_counter()
            k_el = uncoupled_k_max(model, B, f0, n)
            t_pred = time.perf_counter() - t0
            k_rig = uncoupled_k_max(rigid, B, f0, n)
            row = f"{B:5.2f} {f0:6.1f} {n:2d} {k_el:10.2f} {k_rig:10.2f} {1e3 * t_pred:9.2f}"
            for options in (None, LONG):
                meas, t_meas = _measure(uri, B, f0, n, options)
                if meas is None:
                    row += f" | {'trip':>10} {'':8} {'':9} {t_meas:5.2f}"
                    continue
                row += (
                    f" | {meas:10.2f} {100 * (k_el / meas - 1):+8.3f} "
                    f"{100 * (k_rig / meas - 1):+9.2f} {t_meas:5.2f}"
                )
            print(row)


if __name__ == "__main__":
    main()
