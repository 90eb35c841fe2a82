"""Fuzz target: the scene reader ``hapticrig.scene.load_scene`` (TOML scene files).

Contract checked on every input (see tests/fuzz/pyfuzz.py for how to run it):

- a malformed file raises ``SceneError`` naming the file, never another exception;
- an accepted scene is physically meaningful: every number finite, the filter order
  a whole number >= 0 with a positive cut-off whenever it is > 0, a passive hand
  (m_h, b_h, k_h >= 0), an LTI law with a non-zero leading denominator coefficient,
  known experiment types and predictions; and its model-element report (which parts
  of Fig. 2(a) the scene needs) can be produced.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pyfuzz import FuzzFinding, contract_target, main  # noqa: E402


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise FuzzFinding(f"accepted scene has a non-finite {name} = {value!r}")


def make_target() -> Callable[[bytes], None]:
    from hapticrig.scene import (
        EXPERIMENT_TYPES,
        MAX_FILTER_ORDER,
        PREDICTIONS,
        Scene,
        SceneError,
        load_scene,
    )

    def check(scene: Scene, _data: bytes) -> None:
        env, hum = scene.environment, scene.interaction
        for name in ("K", "B", "wall_position"):
            _finite(f"[environment].{name}", getattr(env, name))
        if not isinstance(env.n, int) or not 0 <= env.n <= MAX_FILTER_ORDER:
            raise FuzzFinding(f"accepted filter order n = {env.n!r}")
        if env.f0 is not None and not (math.isfinite(env.f0) and env.f0 > 0.0):
            raise FuzzFinding(f"accepted cut-off f0 = {env.f0!r} Hz")
        if env.n > 0 and env.f0 is None:
            raise FuzzFinding(f"accepted filter order n = {env.n} without a cut-off")
        for c in env.num + env.den:
            _finite("LTI coefficient", c)
        if env.kind == "lti" and (not env.den or env.den[0] == 0.0):
            raise FuzzFinding(f"accepted a non-causal LTI denominator {env.den}")
        for name in ("m_h", "b_h", "k_h"):
            value = getattr(hum, name)
            _finite(f"[interaction].{name}", value)
            if value < 0.0:
                raise FuzzFinding(f"accepted an active hand: {name} = {value}")
        _finite("[interaction].press_force", hum.press_force)
        for e in scene.experiments:
            if e.kind not in EXPERIMENT_TYPES:
                raise FuzzFinding(f"accepted experiment type {e.kind!r}")
        for p in scene.predictions:
            if p not in PREDICTIONS:
                raise FuzzFinding(f"accepted prediction {p!r}")
        if not scene.device:
            raise FuzzFinding("accepted a scene without a device")
        scene.model_elements(c=0.1, delta=1e-5, td=0.0, b=0.0)

    return contract_target(load_scene, SceneError, ".toml", check)


if __name__ == "__main__":
    main(make_target, also_instrument=["tomllib"])
