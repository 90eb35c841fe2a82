"""The rigid-plant analysis results, for the snapshot test (test_rigid_snapshot.py).

``python rigid_snapshot.py OUT.json`` writes them; data/rigid_snapshot.json was
written by the code of commit 1e58ede, before the analysis learnt the plant
elements (issue 14), so the test checks that with no elements every condition
still gives that code's numbers.
"""

import json
import math
import sys

import numpy as np

import hapticrig as hr
from hapticrig.analysis import (
    HumanImpedance,
    characteristic_polynomials,
    coupled_stability,
    effective_impedance,
    law_stability,
    lti_q,
    malicious_k_max,
    passivity_k_interval,
    predict_limit_cycle,
    quantization_passive_k_max,
    sampled_data_passive,
    spring_damper_q,
    uncoupled_lc_k_max,
    uncoupled_stability,
    zoh_plant,
)
from hapticrig.analysis.regions import classify


def f(x):
    x = float(x)
    return x if math.isfinite(x) else repr(x)


def arr(a):
    a = np.asarray(a)
    if np.iscomplexobj(a):
        return [[f(z.real), f(z.imag)] for z in a.ravel()]
    return [f(z) for z in a.ravel()]


def compute():
    """Every result of the snapshot, as a JSON-ready dict."""
    DEV = {
        "base": dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=0.0),
        "delay3_fast": dict(m=0.25, b=0.5, c=0.1, delta=1e-5, T=1e-5, td=3e-5),
        "phantomlike": dict(m=0.094, b=0.1, c=0.09, delta=2.4e-5, T=1e-3, td=1e-3),
        "heavy_slow": dict(m=2.0, b=3.0, c=0.5, delta=1e-4, T=2e-3, td=4e-3),
    }
    LAWS = [(0.0, None, 0), (5.0, 50.0, 2), (2.0, 100.0, 1), (-0.5, 30.0, 3), (14.74, 80.0, 4)]
    HUMANS = [HumanImpedance(0.2, 2.0, 0.0), HumanImpedance(0.5, 5.0, 300.0)]
    out = {"devices": DEV, "laws": LAWS, "humans": [list(h) for h in HUMANS], "results": {}}
    R = out["results"]
    for name, d in DEV.items():
        dev = hr.DeviceModel(**d)
        for h in [None, *HUMANS]:
            g = zoh_plant(d["m"], d["b"], d["T"], h)
            key = f"{name}/plant/{None if h is None else list(h)}"
            R[key] = dict(
                b1=f(g.b1),
                g0=f(g.g0),
                trace_E=f(g.trace_E),
                det_E=f(g.det_E),
                pole_offsets=arr(g.pole_offsets),
                zero_offset=f(g.zero_offset),
                num=arr(g.num),
                den=arr(g.den),
                at_offset=arr(g.at_offset(np.expm1(1j * np.array([1e-4, 0.3, 2.0, 3.1])))),
            )
        for B, f0, n in LAWS:
            lk = f"{name}/{B}/{f0}/{n}"
            st = uncoupled_stability(dev, 200.0, B, f0, n)
            R[lk + "/uncoupled"] = dict(
                stable=st.stable,
                gm=f(st.gain_margin),
                w_star=f(st.w_star),
                k_max=f(st.k_max),
                rho=f(st.spectral_radius),
                intervals=[[f(a), f(b)] for a, b in st.intervals],
                poles=arr(np.sort_complex(st.poles)),
            )
            cp = characteristic_polynomials(dev, B, f0, n)
            R[lk + "/charpoly"] = dict(P=arr(cp.P), R=arr(cp.R), s0=f(cp.s0))
            for h in HUMANS:
                cs = coupled_stability(dev, 200.0, B, f0, n, h)
                R[lk + f"/coupled/{list(h)}"] = dict(
                    stable=cs.stable,
                    k_max=f(cs.k_max),
                    w_star=f(cs.w_star),
                    intervals=[[f(a), f(b)] for a, b in cs.intervals],
                )
            R[lk + "/extra_damping"] = f(
                uncoupled_stability(dev, 100.0, B, f0, n, extra_damping=0.7).k_max
            )
            q = spring_damper_q(200.0, B, f0, n, round(d["td"] / d["T"]), d["T"])
            ps = sampled_data_passive(dev, q)
            R[lk + "/passive"] = dict(
                passive=ps.passive, need=f(ps.required_damping), w=f(ps.w_worst)
            )
            R[lk + "/passive_interval"] = [f(x) for x in passivity_k_interval(dev, B, f0, n)]
            R[lk + "/quant"] = [
                f(quantization_passive_k_max(dev, B, f0, n)),
                f(malicious_k_max(dev, B, f0, n)),
                f(uncoupled_lc_k_max(dev, B, f0, n)),
            ]
            lc = predict_limit_cycle(
                dev, 0.5 * st.k_max if math.isfinite(st.k_max) and st.k_max > 0 else 100.0, B, f0, n
            )
            R[lk + "/lc"] = dict(
                exists=lc.exists,
                w=f(lc.w_star),
                A=f(lc.amplitude_intervals),
                gm=f(lc.gain_margin),
                amps=[f(a) for a in lc.all_amplitudes],
            )
            c = classify(dev, 300.0, B, f0, n)
            R[lk + "/classify"] = {
                k: (f(v) if isinstance(v, float) else v) for k, v in c._asdict().items()
            }
            ei = effective_impedance(dev, 300.0, B, f0, n, np.array([1.0, 30.0, 300.0]))
            R[lk + "/eff"] = dict(K=arr(ei.K_eff), B=arr(ei.B_eff))
        q = lti_q([300.0, -280.0], [1.0, -0.5], d["T"])
        for h in [None, *HUMANS]:
            ls = law_stability(dev, q, h)
            R[f"{name}/law/{None if h is None else list(h)}"] = dict(
                stable=ls.stable, rho=f(ls.spectral_radius), gm=f(ls.gain_margin), w=f(ls.w_star)
            )
    return out


if __name__ == "__main__":
    json.dump(compute(), open(sys.argv[1], "w"), indent=1)
