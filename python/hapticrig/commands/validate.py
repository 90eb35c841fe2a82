"""``hapticrig validate``: run a Section VI validation experiment, measured vs predicted."""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from typing import Any

from ..analysis.stability import uncoupled_k_max
from ..experiments import (
    LimitCycleOptions,
    PrimedUser,
    StabilityRampOptions,
    find_malicious_onset,
    find_uncoupled_onset,
    human_like_scripts,
    measure_uncoupled_k_max,
    run_malicious_touch,
    run_uncoupled_limit_cycle,
)
from ..experiments.device_trials import (
    current_settings,
    device_trial_settings,
    record_malicious_touch,
    scripted_user_refusal,
)
from ..experiments.trials import device_model, device_uri, with_query
from ..live import add_live_arguments, with_live_view

__all__ = ["register"]

EXPERIMENTS = ("stability", "uncoupled-limit-cycle", "malicious-touch")

EPILOG = """examples:
  # Fig. 20 point: uncoupled K_max of the Phantom with td = 5 ms
  hapticrig validate --experiment stability --B 0.5 --f0 30 --n 2 --td 0.005
  # the whole Fig. 20 grid, as JSON, with the figure
  hapticrig validate --experiment stability --B 0 0.5 1 --f0 20 30 50 100 --n 1 2 3 \\
      --td 0.005 --json --plot fig20.png
  # friction off: measured against the exact boundary (21)
  hapticrig validate --device "sim://phantom?c=0" --experiment stability --B 1 --f0 50 --n 1 \\
      --td 0.005
  # Fig. 21: primed malicious user's onset against (52), Delta = 1.5 mm
  hapticrig validate --experiment malicious-touch --delta 1.5e-3 --B 0 0.1 0.2 0.4 --f0 30 --n 1
  # malicious touch at the paper's anchors K = 30 and 150 N/m (B = 0.2), human-like presses
  hapticrig validate --experiment malicious-touch --delta 1.5e-3 --B 0.2 --f0 30 --n 1 \\
      --K 30 150 --user human --json
  # uncoupled limit cycles at K = 150 and 350 N/m with force histories (Fig. 21(c))
  hapticrig validate --experiment uncoupled-limit-cycle --delta 1.5e-3 --B 0.2 --f0 30 --n 1 \\
      --K 150 350 --plot fig21c.png
  # a scene's experiments (its [[experiment]] tables), on its device or another one
  hapticrig validate --scene calibration/phantom/fig20.toml
  hapticrig validate --scene calibration/phantom/fig21.toml --device "sim://phantom?delta=0.002"
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="run a validation experiment (Section VI) and compare with the prediction",
        description=(
            "Run a validation experiment of the paper's Section VI on a device and print "
            "what was measured beside what the analysis predicts, with their ratio. "
            "stability: impulse, envelope-growth detector, coarse K ramp then bisection; "
            "compared with Inequality (21) and with the friction-corrected boundary at the "
            "impulse's amplitude. uncoupled-limit-cycle: impulse, then a sustained bounded "
            "oscillation after the transient; compared with (53) and Eq. (27). "
            "malicious-touch: a primed worst-case user on the back-and-forth orbit (or "
            "human-like light presses); compared with (52). Without --K the limit-cycle "
            "experiments search for the onset K."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--device",
        default=None,
        help="device URI or model file/name (default sim://phantom, or the scene's device)",
    )
    p.add_argument(
        "--scene",
        default=None,
        metavar="FILE",
        help="run a scene file's experiments (--device overrides its device)",
    )
    p.add_argument("--experiment", default=None, choices=EXPERIMENTS)
    p.add_argument("--B", type=float, nargs="+", default=None, help="virtual damping [Ns/m]")
    p.add_argument("--f0", type=float, nargs="+", default=None, help="filter cut-off [Hz]")
    p.add_argument("--n", type=int, nargs="+", default=None, help="filter order")
    p.add_argument(
        "--K",
        type=float,
        nargs="+",
        default=None,
        help="stiffness [N/m] for the limit-cycle experiments (default: search the onset)",
    )
    group = p.add_argument_group("device overrides (appended to a sim:// URI's query)")
    group.add_argument("--td", type=float, default=None, help="delay [s]")
    group.add_argument("--c", type=float, default=None, help="Coulomb friction [N]")
    group.add_argument("--delta", type=float, default=None, help="quantization interval [m]")
    group.add_argument("--kappa", type=float, default=None, help="encoder initialization κ")
    p.add_argument(
        "--v0",
        type=float,
        default=None,
        help="impulse's initial velocity [m/s] (default 1.0 for stability, 0.3 uncoupled)",
    )
    p.add_argument(
        "--rel-tol",
        type=float,
        default=1e-3,
        help="bisection tolerance, relative (default 1e-3)",
    )
    p.add_argument(
        "--user",
        choices=("primed", "human"),
        default="primed",
        help="malicious-touch user: primed worst case or a sweep of human-like presses",
    )
    hw = p.add_argument_group("real devices (hid://, usb://): the loop runs paced, with safety")
    hw.add_argument(
        "--model",
        default=None,
        metavar="FILE|NAME",
        help="the real device's model for the predictions (or put #model=FILE in the URI)",
    )
    hw.add_argument(
        "--clock",
        choices=("device", "host"),
        default="device",
        help="pace trials on the device's reports (default) or on host deadlines",
    )
    hw.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="malicious-touch on a real device: record a person's touch for S seconds and "
        "run the vibration detector (the scripted users are simulated only)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    add_live_arguments(p)
    p.add_argument("--plot", default=None, metavar="PNG", help="save a figure like Fig. 20/21")
    p.set_defaults(func=with_live_view(_run))


def _device(args: argparse.Namespace) -> str:
    keys = {
        name: getattr(args, name)
        for name in ("td", "c", "delta", "kappa")
        if getattr(args, name) is not None
    }
    uri = device_uri(args.device)
    if keys and not uri.startswith("sim://"):
        raise ValueError(
            f"--td/--c/--delta/--kappa override a simulated device; {args.device!r} is not one"
        )
    if not uri.startswith("sim://"):
        if args.model is not None:
            uri = f"{uri.partition('#')[0]}#model={args.model}"
        return uri
    return with_query(uri, keys)


def _configs(args: argparse.Namespace) -> list[tuple[float, float, int]]:
    return list(itertools.product(args.B, args.f0, args.n))


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    """JSON cannot hold NaN/inf: they become null (with the value named in a string)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, dict):
            out[k] = _clean(v)
        elif isinstance(v, list):
            out[k] = [_clean(x) if isinstance(x, dict) else x for x in v]
        else:
            out[k] = v
    return out


def _emit(args: argparse.Namespace, rows: list[dict[str, Any]], device: str) -> None:
    if len(rows) == 1:
        payload: dict[str, Any] = {"experiment": args.experiment, "device": device, **rows[0]}
    else:
        payload = {"experiment": args.experiment, "device": device, "results": rows}
    print(json.dumps(_clean(payload), indent=2))


def _run_scene(args: argparse.Namespace) -> int:
    from ..scene import load_scene
    from ..scene_run import run_scene

    for flag in ("experiment", "B", "f0", "n", "K"):
        if getattr(args, flag) is not None:
            raise ValueError(
                f"--scene takes its experiments from the file; drop --{flag} "
                "(or drop --scene to give the experiment on the command line)"
            )
    scene = load_scene(args.scene)
    if args.device is None:
        args.device = scene.device
    device = _device(args)
    result = run_scene(
        scene, device, rel_tol=args.rel_tol, stream=sys.stderr if args.json else sys.stdout
    )
    if args.json:
        print(json.dumps(_clean(result.to_dict()), indent=2))
    return 0


def _run(args: argparse.Namespace) -> int:
    if args.scene is not None:
        return _run_scene(args)
    missing = [f"--{f}" for f in ("experiment", "B", "f0", "n") if getattr(args, f) is None]
    if missing:
        raise ValueError(
            f"validate needs {', '.join(missing)} (or --scene FILE); e.g. "
            "hapticrig validate --experiment stability --B 0.5 --f0 30 --n 2 --td 0.005"
        )
    if args.device is None:
        args.device = "sim://phantom"
    device = _device(args)
    model = device_model(device)
    if not device.startswith("sim://"):
        with device_trial_settings(current_settings()._replace(clock=args.clock)):
            if args.experiment == "malicious-touch":
                return _recorded_touch(args, device)
            if args.experiment == "stability":
                return _stability(args, device, model)
            return _uncoupled(args, device, model)
    if args.experiment == "stability":
        return _stability(args, device, model)
    if args.experiment == "uncoupled-limit-cycle":
        return _uncoupled(args, device, model)
    return _malicious(args, device, model)


def _fmt(x: float, spec: str = "10.3f") -> str:
    return format(x, spec) if x is not None and math.isfinite(x) else f"{'-':>10s}"


def _stability(args: argparse.Namespace, device: str, model) -> int:
    opts = StabilityRampOptions(
        impulse_velocity_m_s=1.0 if args.v0 is None else args.v0, rel_tol=args.rel_tol
    )
    results = []
    for B, f0, n in _configs(args):
        results.append(measure_uncoupled_k_max(device, B, f0, n, opts))
    rows = []
    for r in results:
        d = r.to_dict()
        d.pop("trials")
        d["trials"] = len(r.trials)
        rows.append(d)
    if args.json:
        _emit(args, rows, device)
    else:
        print(
            f"uncoupled stability ramp on {device} (impulse v0 = {opts.impulse_velocity_m_s:g} m/s,"
            f" bisection to {opts.rel_tol:g} relative)"
        )
        print(
            f"{'B':>5s} {'f0':>6s} {'n':>2s} {'measured':>10s} {'(21)':>10s} {'ratio':>7s}"
            f" {'friction':>10s} {'ratio':>7s} {'V [m/s]':>8s}"
        )
        for r in results:
            print(
                f"{r.B:5.2f} {r.f0:6.1f} {r.n:2d} {r.measured_K_max:10.3f} "
                f"{r.predicted_K_max:10.3f} {r.ratio:7.4f} {r.predicted_K_max_friction:10.3f} "
                f"{r.ratio_friction:7.4f} {r.oscillation_velocity_m_s:8.3f}"
            )
    if args.plot:
        from ..experiments.plotting import plot_stability_boundaries

        plot_stability_boundaries(model, results, args.plot)
        print(f"figure written to {args.plot}", file=sys.stderr)
    return 0


def _limit_rows(results, extra: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        d = r.to_dict()
        if extra:
            d.update(extra)
        rows.append(d)
    return rows


def _print_trials(title: str, results) -> None:
    print(title)
    print(
        f"{'B':>5s} {'f0':>6s} {'n':>2s} {'K':>9s} {'cycle':>6s} {'amp [cnt]':>9s} "
        f"{'f [Hz]':>8s} {'onset':>9s} {'pred':>6s} {'pred f':>8s}"
    )
    for r in results:
        print(
            f"{r.B:5.2f} {r.f0:6.1f} {r.n:2d} {r.K:9.3f} {str(r.limit_cycle):>6s} "
            f"{r.amplitude_counts:9.2f} {_fmt(r.frequency_hz, '8.2f')} "
            f"{r.predicted_onset_K:9.3f} {str(r.predicted_limit_cycle):>6s} "
            f"{_fmt(r.predicted_frequency_hz, '8.2f')}"
        )


def _print_onsets(title: str, rows: list[dict[str, Any]]) -> None:
    print(title)
    print(
        f"{'B':>5s} {'f0':>6s} {'n':>2s} {'onset K':>10s} {'predicted':>10s} {'ratio':>7s}"
        f" {'amp [cnt]':>9s} {'f [Hz]':>8s}"
    )
    for d in rows:
        print(
            f"{d['B']:5.2f} {d['f0']:6.1f} {d['n']:2d} {_fmt(d['onset_K'])} "
            f"{_fmt(d['predicted_onset_K'])} {_fmt(d['ratio'], '7.4f')} "
            f"{_fmt(d['amplitude_counts'], '9.2f')} {_fmt(d['frequency_hz'], '8.2f')}"
        )


def _onset_row(B, f0, n, onset, first, extra: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"B": B, "f0": f0, "n": n}
    row.update(onset.to_dict())
    row.pop("first_cycle")
    row.pop("trials")
    row["trials"] = len(onset.trials)
    row["limit_cycle"] = first is not None and first.limit_cycle
    row["amplitude_counts"] = first.amplitude_counts if first is not None else math.nan
    row["frequency_hz"] = first.frequency_hz if first is not None else math.nan
    row.update(extra)
    return row


def _uncoupled(args: argparse.Namespace, device: str, model) -> int:
    opts = LimitCycleOptions(impulse_velocity_m_s=0.3 if args.v0 is None else args.v0)
    if args.K is not None:
        results = [
            run_uncoupled_limit_cycle(device, K, B, f0, n, opts, keep_record=bool(args.plot))
            for (B, f0, n), K in itertools.product(_configs(args), args.K)
        ]
        if args.json:
            _emit(args, _limit_rows(results), device)
        else:
            _print_trials(f"uncoupled limit cycles on {device}", results)
        if args.plot:
            from ..experiments.plotting import plot_force_histories

            plot_force_histories(results, args.plot, title=f"uncoupled, {device}")
            print(f"figure written to {args.plot}", file=sys.stderr)
        return 0
    rows = []
    onsets = []
    for B, f0, n in _configs(args):
        k_max = uncoupled_k_max(model, B, f0, n)
        grid = [k_max * (0.02 + 0.975 * i / 39) for i in range(40)]
        res = find_uncoupled_onset(device, B, f0, n, grid, opts)
        onsets.append((B, res.onset_K))
        extra = {"K_max_stability": k_max, "grid_top_K": grid[-1]}
        rows.append(_onset_row(B, f0, n, res, res.first_cycle, extra))
    if args.json:
        _emit(args, rows, device)
    else:
        _print_onsets(
            f"uncoupled limit-cycle onset on {device} (K grid of 40 up to 0.995 K_max; "
            "'-' = no cycle found)",
            rows,
        )
    if args.plot:
        _plot_onsets(args, model, uncoupled=onsets)
    return 0


def _malicious(args: argparse.Namespace, device: str, model) -> int:
    if args.K is not None:
        results = []
        for (B, f0, n), K in itertools.product(_configs(args), args.K):
            if args.user == "primed":
                results.append(
                    run_malicious_touch(device, K, B, f0, n, PrimedUser(), keep_record=True)
                )
            else:
                trials = [
                    run_malicious_touch(device, K, B, f0, n, u, keep_record=True)
                    for u in human_like_scripts(model, K)
                ]
                hits = [t for t in trials if t.limit_cycle]
                results.append(hits[0] if hits else trials[0])
        if args.json:
            _emit(args, _limit_rows(results), device)
        else:
            who = "primed user" if args.user == "primed" else "human-like presses (any hit)"
            _print_trials(f"malicious touch on {device}, {who}", results)
        if args.plot:
            from ..experiments.plotting import plot_force_histories

            plot_force_histories(results, args.plot, title=f"malicious touch, {device}")
            print(f"figure written to {args.plot}", file=sys.stderr)
        return 0
    if args.user != "primed":
        raise ValueError("the onset search uses the primed user; give --K for human-like presses")
    rows = []
    onsets = []
    for B, f0, n in _configs(args):
        res = find_malicious_onset(device, B, f0, n, rel_tol=args.rel_tol)
        onsets.append((B, res.onset_K))
        rows.append(_onset_row(B, f0, n, res, res.first_cycle, {"bracket": list(res.bracket)}))
    if args.json:
        _emit(args, rows, device)
    else:
        _print_onsets(f"primed malicious-touch onset on {device}", rows)
    if args.plot:
        _plot_onsets(args, model, malicious=onsets)
    return 0


def _recorded_touch(args: argparse.Namespace, device: str) -> int:
    """Malicious touch on a real device: record a person's touch, detect vibration."""
    if args.duration is None or args.K is None:
        raise ValueError(
            f"{scripted_user_refusal(device)}; give --duration SECONDS and --K for the recording"
        )
    print(
        f"recording {args.duration:g} s per stiffness on {device}: the scripted users are "
        "simulated only; press the handle lightly now",
        file=sys.stderr,
    )
    results = [
        record_malicious_touch(device, K, B, f0, n, duration_s=args.duration, keep_record=True)
        for (B, f0, n), K in itertools.product(_configs(args), args.K)
    ]
    if args.json:
        _emit(args, _limit_rows(results), device)
    else:
        _print_trials(f"recorded touch on {device}", results)
    if args.plot:
        from ..experiments.plotting import plot_force_histories

        plot_force_histories(results, args.plot, title=f"recorded touch, {device}")
        print(f"figure written to {args.plot}", file=sys.stderr)
    return 0


def _plot_onsets(args, model, *, malicious=(), uncoupled=()) -> None:
    from ..experiments.plotting import plot_quantization_boundaries

    f0, n = args.f0[0], args.n[0]
    plot_quantization_boundaries(
        model, f0, n, malicious=malicious, uncoupled=uncoupled, path=args.plot
    )
    print(f"figure written to {args.plot}", file=sys.stderr)
