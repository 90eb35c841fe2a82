"""Speed against accuracy of the validation experiments' knobs (prints a table).

Stability ramp on the frictionless Phantom (td = 5 ms, where the exact answer
is Inequality 21): bisection tolerance and analysed record length against the
error of the measured K_max and the wall time. Malicious-touch onset in the
Fig. 21 setting (exact answer: (52)): the primed user's initial offset and
the analysis window against the onset error and the wall time.

What limits the error at 10 analysed periods: the detector sees the envelope
of a ~32 mm ring through a 52.5 um encoder, delta / A = 1.6e-3 over the record,
i.e. about 4e-4 growth per 2-period window over the 4 windows analysed, which
is the growth of a trial 3e-4 above K_max. Within that distance of the boundary
the verdict depends on where the ring's peaks fall on the count grid, which the
excitation shifts: at B = 0.5, f0 = 30 Hz, n = 2 the trial at
(1 + 3.1e-4) K_max reads four equal window peaks (growth 1.0, "not growing")
after the force pulse and 1 + 3.3e-4 after an initial velocity, so the ramp's
bracket ends one bisection step apart (errors 6.9e-4 and 6.6e-5). It is the
record's resolution, not a bias: at 30 periods (~1e-4 resolution) both
excitations give 6.6e-5 on all three configurations.

    PYTHONPATH=python:build/NAME/python \
        python tests/bench/bench_validation_experiments.py [--repeat N] \
        [--before OLD/python:OLD/build/NAME/python [--rounds R]]

Each experiment runs once untimed first (the first call imports scipy's
linear algebra and fills caches: seconds on a loaded machine, which would
otherwise land on the first row only), and each row's time is the best of
``--repeat`` runs (default 1; use 3 or more to compare two trees on a shared
machine, where other work makes single runs noisy). Beside the wall time the
table gives the process CPU time, the steadier figure when other jobs share
the cores.

``--before PATH`` compares this tree with an older one in the same run: PATH
is the PYTHONPATH of the older tree (its python/ directory and the build
directory holding its ``_core``, e.g. a detached worktree
``git worktree add --detach ../old REV`` built in its own build directory).
The script runs itself in a subprocess on each tree (``--json``), ``--rounds``
times (default 3), alternating which tree goes first, and prints for each row
the best CPU and wall time of each tree over all rounds and their ratio
(after / before), and whether both trees gave the same errors and trial
counts.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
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


def _best(repeat: int, run):  # type: ignore[no-untyped-def]
    """(result of the last run, best wall time [s], best CPU time [s]) of ``repeat`` runs."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = run()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return out, wall, cpu


STAB_TITLE = "stability ramp, c = 0 (3 configurations): worst |K_max/(21) - 1| and time"
MAL_TITLE = "primed malicious onset, B = 0.2: |onset/(52) - 1| and time"


def bench_stability(repeat: int = 1, rows: list[dict] | None = None) -> None:
    """Print the stability-ramp table; append its rows to ``rows`` (if given) instead."""
    model = device_model(STAB)
    measure_uncoupled_k_max(STAB, *CONFIGS[0], StabilityRampOptions(rel_tol=1e-2))  # warm-up
    exact = {cfg: uncoupled_k_max(model, *cfg) for cfg in CONFIGS}
    if rows is None:
        print(STAB_TITLE)
        print(
            f"{'rel_tol':>8s} {'periods':>8s} {'worst err':>10s} {'trials':>7s} {'time [s]':>9s} "
            f"{'cpu [s]':>8s}"
        )
    for periods in (10.0, 30.0):
        for tol in (1e-2, 3e-3, 1e-3, 3e-4):
            opts = StabilityRampOptions(rel_tol=tol, duration_periods=periods)
            results, dt, cpu = _best(
                repeat, lambda o=opts: [measure_uncoupled_k_max(STAB, *c, o) for c in CONFIGS]
            )
            worst = max(
                abs(r.measured_K_max / exact[c] - 1.0)
                for r, c in zip(results, CONFIGS, strict=True)
            )
            trials = sum(len(r.trials) for r in results)
            if rows is not None:
                key = f"ramp rel_tol {tol:.0e} periods {periods:.0f}"
                rows.append(dict(key=key, err=worst, trials=trials, wall=dt, cpu=cpu))
                continue
            print(f"{tol:8.0e} {periods:8.0f} {worst:10.2e} {trials:7d} {dt:9.3f} {cpu:8.3f}")


def bench_malicious(repeat: int = 1, rows: list[dict] | None = None) -> None:
    """Print the malicious-onset table; append its rows to ``rows`` (if given) instead."""
    model = device_model(FIG21)
    B, f0, n = 0.2, 30.0, 1
    exact = malicious_k_max(model, B, f0, n)
    find_malicious_onset(FIG21, B, f0, n, PrimedUser(offset_m=4e-6))  # warm-up
    if rows is None:
        print("\n" + MAL_TITLE)
        print(
            f"{'offset um':>9s} {'analyse s':>9s} {'error':>9s} {'trials':>7s} {'time [s]':>9s} "
            f"{'cpu [s]':>8s}"
        )
    for offset in (0.5e-6, 1e-6, 4e-6):
        for analyse in (1.0, 2.0, 4.0):
            user, opts = PrimedUser(offset_m=offset), MaliciousTouchOptions(analyse_s=analyse)
            r, dt, cpu = _best(
                repeat, lambda u=user, o=opts: find_malicious_onset(FIG21, B, f0, n, u, o)
            )
            err = abs(r.onset_K / exact - 1.0)
            if rows is not None:
                key = f"onset offset {offset * 1e6:.1f} um analyse {analyse:.0f} s"
                rows.append(dict(key=key, err=err, trials=len(r.trials), wall=dt, cpu=cpu))
                continue
            print(
                f"{offset * 1e6:9.1f} {analyse:9.1f} {err:9.2e} {len(r.trials):7d} {dt:9.3f} "
                f"{cpu:8.3f}"
            )


def _tree_rows(pythonpath: str, repeat: int) -> list[dict]:
    """The rows of this script run on the tree at ``pythonpath`` (a subprocess)."""
    env = dict(os.environ, PYTHONPATH=pythonpath)
    cmd = [sys.executable, os.path.abspath(__file__), "--repeat", str(repeat), "--json"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("JSON")), None)
    if proc.returncode != 0 or line is None:
        raise SystemExit(
            f"the bench failed on PYTHONPATH={pythonpath!r} (exit {proc.returncode}):\n"
            f"{proc.stderr[-3000:]}"
        )
    return json.loads(line[4:])


def side_by_side(before: str, after: str, repeat: int, rounds: int) -> None:
    """Both trees, ``rounds`` times alternating, best CPU and wall time of each row."""
    best: dict[str, dict[str, dict]] = {"before": {}, "after": {}}
    order = [("before", before), ("after", after)]
    for i in range(rounds):
        for label, path in order if i % 2 == 0 else order[::-1]:
            for row in _tree_rows(path, repeat):
                old = best[label].get(row["key"])
                if old is None:
                    best[label][row["key"]] = dict(row)
                else:
                    old["wall"] = min(old["wall"], row["wall"])
                    old["cpu"] = min(old["cpu"], row["cpu"])
    print(f"before: PYTHONPATH={before}\nafter:  PYTHONPATH={after}")
    print(f"best of {rounds} rounds x {repeat} runs; ratio = after / before")
    print(
        f"{'row':42s} {'cpu before':>10s} {'cpu after':>10s} {'ratio':>6s} "
        f"{'wall before':>11s} {'wall after':>10s} {'ratio':>6s} {'same':>5s}"
    )
    same_all = True
    for key, b in best["before"].items():
        a = best["after"][key]
        same = a["err"] == b["err"] and a["trials"] == b["trials"]
        same_all &= same
        print(
            f"{key:42s} {b['cpu'] * 1e3:8.2f}ms {a['cpu'] * 1e3:8.2f}ms "
            f"{a['cpu'] / b['cpu']:6.3f} {b['wall'] * 1e3:9.2f}ms {a['wall'] * 1e3:8.2f}ms "
            f"{a['wall'] / b['wall']:6.3f} {'yes' if same else 'NO':>5s}"
        )
    for part in ("ramp", "onset"):
        keys = [k for k in best["before"] if k.startswith(part)]
        ratios = [best["after"][k]["cpu"] / best["before"][k]["cpu"] for k in keys]
        total_b = sum(best["before"][k]["cpu"] for k in keys)
        total_a = sum(best["after"][k]["cpu"] for k in keys)
        print(
            f"{part}: CPU ratio {min(ratios):.3f}-{max(ratios):.3f} per row, "
            f"{total_a / total_b:.3f} over the rows summed"
        )
    print(f"same errors and trial counts in every row: {'yes' if same_all else 'NO'}")
    if not same_all:
        print(
            "  (a row marked NO computes a different answer in the two trees; against the "
            "pre-issue-12 tree that is the ramp at 10 periods, whose impulse there was an "
            "initial velocity and is a force pulse now: see the docstring)"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs per row; the best is shown")
    parser.add_argument(
        "--before",
        default="",
        help="PYTHONPATH of an older tree (python/ and its _core's build dir) to compare with",
    )
    parser.add_argument("--rounds", type=int, default=3, help="with --before: runs of each tree")
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON line")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.before:
        side_by_side(args.before, os.environ.get("PYTHONPATH", ""), args.repeat, args.rounds)
    elif args.json:
        rows: list[dict] = []
        bench_stability(args.repeat, rows)
        bench_malicious(args.repeat, rows)
        print("JSON" + json.dumps(rows))
    else:
        bench_stability(args.repeat)
        bench_malicious(args.repeat)
