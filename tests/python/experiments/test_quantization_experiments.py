"""Quantization limit cycles (Section VI-B) in the Fig. 21 setting: the simulated
Phantom with f0 = 30 Hz, n = 1, Delta = 1.5 mm, td = 0, B in {0, 0.1, 0.2, 0.4}.

Run with ``pytest -s`` to see the tables and the paper's anchor points."""

from __future__ import annotations

import numpy as np
import pytest

from hapticrig.analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import (
    HumanLikePress,
    PrimedUser,
    find_malicious_onset,
    find_uncoupled_onset,
    human_like_scripts,
    run_malicious_touch,
    run_uncoupled_limit_cycle,
    trials,
)

FIG21 = "sim://phantom?delta=1.5e-3&td=0"
F0, N = 30.0, 1
BS = (0.0, 0.1, 0.2, 0.4)


@pytest.fixture(scope="module")
def model():
    return trials.device_model(FIG21)


def test_primed_malicious_onset_is_inequality_52(model) -> None:
    # On the back-and-forth orbit the display's alternating force has
    # amplitude |Q(-1)| Delta/2; the conservative primed hand neither adds nor
    # takes energy over a cycle, so the vibration lives iff that beats the
    # stiction c: the onset is K = 2c/Delta - (2B/T) tanh(w0 T/2).
    print("\nprimed malicious user: measured onset against (52)")
    print(f"{'B':>4s} {'onset':>9s} {'(52)':>9s} {'ratio':>7s} {'f [Hz]':>7s} {'amp':>5s}")
    for B in BS:
        r = find_malicious_onset(FIG21, B, F0, N)
        c = r.first_cycle
        print(
            f"{B:4.1f} {r.onset_K:9.3f} {r.predicted_onset_K:9.3f} {r.ratio:7.4f} "
            f"{c.frequency_hz:7.2f} {c.amplitude_counts:5.2f}"
        )
        assert r.predicted_onset_K == pytest.approx(malicious_k_max(model, B, F0, N))
        assert r.ratio == pytest.approx(1.0, abs=0.01)
        # the z = -1 crossing: x_hat alternates every sample across one boundary
        assert c.frequency_hz == pytest.approx(0.5 / model.T, rel=1e-6)
        assert c.amplitude_counts == 0.5


def test_no_human_like_press_vibrates_below_52(model) -> None:
    # Light presses through two hand impedances, swept so the rest position
    # visits every part of an interval around two boundaries: none may find a
    # vibration where even the worst-case orbit cannot sustain one.
    print("\nhuman-like presses (2 hands x 2 boundaries x 8 presses): runs with a cycle")
    for B in BS:
        onset = malicious_k_max(model, B, F0, N)
        row = []
        for frac in (0.5, 0.9, 0.99, 1.3, 2.0):
            K = frac * onset
            hits = [
                run_malicious_touch(FIG21, K, B, F0, N, u).limit_cycle
                for u in human_like_scripts(model, K)
            ]
            row.append(f"{frac:4.2f}x: {sum(hits):2d}/{len(hits)}")
            if frac < 1.0:
                assert not any(hits), (B, K)
        print(f"B = {B:3.1f} (onset {onset:7.2f} N/m): " + "   ".join(row))


def test_no_uncoupled_limit_cycle_below_53(model) -> None:
    # (53) is necessary for uncoupled cycles: none may appear below it. The
    # grid runs on up to the stability boundary, so the table also shows where
    # the Fig. 2(a) model does (or does not) cycle above (53).
    print("\nuncoupled: impulse v0 = 0.3 m/s, 24 K values up to 0.995 K_max")
    for B in BS:
        k_max = uncoupled_k_max(model, B, F0, N)
        lc = uncoupled_lc_k_max(model, B, F0, N)
        grid = np.linspace(0.04, 0.995, 24) * k_max
        res = find_uncoupled_onset(FIG21, B, F0, N, grid, stop_at_first=False)
        cycles = [t.K for t in res.trials if t.limit_cycle]
        print(
            f"B = {B:3.1f}: (53) onset {lc:7.2f} N/m, K_max {k_max:7.2f} N/m, "
            f"cycles at {np.round(cycles, 1).tolist() or 'none'}"
        )
        assert all(K >= lc for K in cycles)


def test_paper_anchor_points_at_B_0_2(model) -> None:
    """Fig. 21(b), (c) at B = 0.2 Ns/m against the simulator.

    Malicious (paper: none at K = 30, cycles at K = 150): reproduced by the
    primed user, (52) puts the onset at 109 N/m. Human-like presses need more
    stiffness than the primed orbit and do not vibrate at 150 N/m.

    Uncoupled (paper: none at K = 150, cycles at K = 350): K = 150 is
    reproduced; K = 350 is not. In the Fig. 2(a) model with c = 0.11 N the
    impulse response rings down, friction stops the mass inside a
    quantization interval where |K x_hat| <= c (x_hat = 0 here, c/K = 0.3 mm
    < Delta/2) and nothing restarts it; the describing function of Eq. (27)
    needs the frictionless loop, and without friction (c = 0) the simulator
    does cycle at K = 350 (one count, at the loop's low-frequency mode).
    (53) is only necessary; the Phantom's vibrations at 350 N/m need what the
    model leaves out (transmission and structural modes, amplifier dynamics,
    friction that is not ideal stick-slip, encoder edge noise).
    """
    B = 0.2
    primed = {K: run_malicious_touch(FIG21, K, B, F0, N, PrimedUser()) for K in (30.0, 150.0)}
    human = {
        K: any(
            run_malicious_touch(FIG21, K, B, F0, N, u).limit_cycle
            for u in human_like_scripts(model, K)
        )
        for K in (30.0, 150.0)
    }
    unc = {K: run_uncoupled_limit_cycle(FIG21, K, B, F0, N) for K in (150.0, 350.0)}
    frictionless = run_uncoupled_limit_cycle(FIG21 + "&c=0", 350.0, B, F0, N)
    print("\nanchors at B = 0.2 Ns/m (paper -> simulator)")
    for K in (30.0, 150.0):
        p = primed[K]
        print(
            f"malicious K = {K:5.1f}: paper {'cycles' if K == 150 else 'none':6s} -> primed "
            f"{p.limit_cycle} ({p.frequency_hz:.1f} Hz, {p.amplitude_counts} counts), "
            f"human-like {human[K]}"
        )
    for K in (150.0, 350.0):
        u = unc[K]
        print(
            f"uncoupled K = {K:5.1f}: paper {'cycles' if K == 350 else 'none':6s} -> "
            f"{u.limit_cycle} ({u.reason})"
        )
    print(
        f"uncoupled K = 350.0 with c = 0: {frictionless.limit_cycle}, "
        f"{frictionless.amplitude_counts} counts at {frictionless.frequency_hz:.2f} Hz"
    )
    assert not primed[30.0].limit_cycle and primed[150.0].limit_cycle
    assert not human[30.0]
    assert not unc[150.0].limit_cycle
    assert not unc[350.0].limit_cycle  # the anchor Fig. 2(a) cannot reproduce
    assert frictionless.limit_cycle and frictionless.amplitude_counts == 1.0


def test_scripted_users_need_quantization_and_name_it() -> None:
    with pytest.raises(ValueError, match="no quantization"):
        run_malicious_touch("sim://phantom?delta=0", 100.0, 0.0, F0, N)
    with pytest.raises(ValueError, match="no quantization"):
        run_uncoupled_limit_cycle("sim://phantom?delta=0", 100.0, 0.0, F0, N)
    with pytest.raises(ValueError, match="K_grid must be a non-empty ascending"):
        find_uncoupled_onset(FIG21, 0.0, F0, N, [2.0, 1.0])


def test_primed_user_scene_centres_the_orbit_on_a_boundary(model) -> None:
    # kappa = 0.5: boundary 1 lies at Delta/2 between the readings 0 and Delta;
    # the hand rings at half the sample rate and presses with the orbit's mean
    # display force K Delta/2.
    s = PrimedUser().scene(model, 0.5, 100.0)
    assert s["x_hand"] == pytest.approx(0.75e-3)
    assert s["F_ext"] == pytest.approx(100.0 * 0.75e-3)
    assert np.sqrt(s["k_h"] / model.m) == pytest.approx(np.pi / model.T)
    assert s["x0"] < s["x_hand"] and s["b_h"] == 0.0
    h = HumanLikePress(0.2)
    assert h.scene(model, 0.5, 100.0)["F_ext"] == 0.2
