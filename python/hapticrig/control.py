"""Virtual environments (control laws), run in C++ in the loop tick.

A law maps the quantized position x̂ [m] to the actuator force [N] once per
sample, F = -(q * x̂) (so a spring returns -K x̂). Linear laws expose
``impulse_response(n)`` = q(0..n-1) of Q(z), computed by the law's own update,
which the analysis uses as the shared definition of Q(z).

- :class:`SpringDamperLaw` ``(K, B=0, f0=0, n=0, k=0, T=0.001)``: Eq. (15),
  Q(z) = [K + B H(z)^n D(z)] z^-k.
- :class:`LtiLaw` ``.from_tf(num, den)`` / ``.from_sos(sos)``: any causal LTI
  law in z^-1.
- :class:`VirtualWall` ``(K, B=0, f0=0, n=0, k=0, T=0.001, *, wall_position=0,
  direction=1)``: the spring-damper on penetration only, never pulling.
- :class:`ControlLaw`: subclass in Python with ``update(x_hat) -> float`` and
  ``reset()`` (call ``super().__init__()``); an exception or a non-finite
  force stops a simulation with an error naming it.

Any of them runs on any device with :func:`hapticrig.loop.run_law` (the real-time
loop, its safety monitor and log); a Python law on a paced clock must keep time.
"""

from __future__ import annotations

from ._core import ControlLaw, LinearLaw, LtiLaw, SpringDamperLaw, VirtualWall

__all__ = ["ControlLaw", "LinearLaw", "LtiLaw", "SpringDamperLaw", "VirtualWall"]
