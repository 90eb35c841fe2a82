"""Which law an experiment renders: one small spec, built into the loop's law object.

A :class:`LawSpec` names a law family and the parameters that are not the
experiment's to vary; the experiment supplies the gains (K, B, f0, n) of
each trial and :meth:`LawSpec.build` makes the law object
:func:`hapticrig.run_law` runs, while :meth:`LawSpec.q` gives the Q(z) the
analysis predicts with (the same definitions, :mod:`hapticrig.analysis.transfer_function`):

* ``spring-damper`` -- Eq. (15), ``SpringDamperLaw``;
* ``wall`` -- the unilateral wall, ``VirtualWall``: Eq. (15) on penetration
  past ``wall_position`` [m] only, never pulling; inside the wall its Q(z)
  is the spring-damper's;
* ``lti`` -- a general causal law Q(z) = num / den in powers of z^-1
  (force per metre), ``LtiLaw.from_tf``; it has no gains to vary.

The text form (``hapticrig validate --law``) is ``spring-damper``, ``wall``,
``wall:POSITION_M`` or ``lti:FILE`` with FILE a JSON or TOML file holding
``num = [...]`` and ``den = [...]``.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..analysis.transfer_function import lti_q, spring_damper_q
from ..control import LtiLaw, SpringDamperLaw, VirtualWall

__all__ = ["LAW_KINDS", "LawSpec"]

LAW_KINDS = ("spring-damper", "wall", "lti")


@dataclass(frozen=True)
class LawSpec:
    """A law family and its fixed parameters (units in the names).

    Attributes
    ----------
    kind : str
        ``"spring-damper"``, ``"wall"`` or ``"lti"``.
    K : float
        Virtual stiffness [N/m] (spring-damper and wall; the default gains).
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Velocity filter cut-off [Hz]; None without a filter.
    n : int
        Velocity filter order (0: none).
    wall_position : float
        Wall position [m] (wall only).
    num, den : tuple of float
        Q(z) coefficients in powers of z^-1 (lti only).
    """

    kind: str = "spring-damper"
    K: float = 0.0
    B: float = 0.0
    f0: float | None = None
    n: int = 0
    wall_position: float = 0.0
    num: tuple[float, ...] = ()
    den: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in LAW_KINDS:
            raise ValueError(f"law {self.kind!r} is not known; use one of {', '.join(LAW_KINDS)}")
        if self.kind == "lti" and (not self.den or self.den[0] == 0.0):
            raise ValueError(
                f"an LTI law needs den with a non-zero first coefficient (causal, in powers of "
                f"z^-1), got den = {list(self.den)}"
            )

    @property
    def has_gains(self) -> bool:
        """True when an experiment may vary K, B, f0, n (not for a fixed LTI law)."""
        return self.kind != "lti"

    @property
    def has_velocity_filter(self) -> bool:
        """True when a velocity estimate and its filter are needed."""
        return self.kind != "lti" and self.B != 0.0 and self.n > 0 and self.f0 is not None

    @property
    def has_velocity_estimate(self) -> bool:
        """True when the law uses a velocity estimate (B != 0)."""
        return self.kind != "lti" and self.B != 0.0

    @classmethod
    def parse(cls, text: str) -> LawSpec:
        """Read ``spring-damper``, ``wall``, ``wall:POSITION_M`` or ``lti:FILE``.

        Raises
        ------
        ValueError
            Unknown family, bad wall position or unreadable LTI file; the
            message names the text and the accepted forms.
        """
        kind, sep, arg = text.partition(":")
        forms = "spring-damper, wall, wall:POSITION_M or lti:FILE (JSON/TOML with num, den)"
        if kind == "spring-damper" and not sep:
            return cls("spring-damper")
        if kind == "wall":
            if not sep:
                return cls("wall")
            try:
                position = float(arg)
            except ValueError:
                position = math.nan
            if not math.isfinite(position):
                raise ValueError(f"law {text!r}: the wall position must be metres, e.g. wall:0.01")
            return cls("wall", wall_position=position)
        if kind == "lti" and arg:
            return cls.from_file(arg)
        raise ValueError(f"law {text!r} is not understood; use {forms}")

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> LawSpec:
        """An LTI law from a JSON or TOML file with ``num`` and ``den`` (powers of z^-1)."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ValueError(f"LTI law file {str(p)!r} cannot be read: {exc.strerror}") from exc
        try:
            data = tomllib.loads(text) if p.suffix == ".toml" else json.loads(text)
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"LTI law file {str(p)!r} is not valid JSON/TOML: {exc}") from exc
        coefficients = []
        for key in ("num", "den"):
            value = data.get(key) if isinstance(data, dict) else None
            if not (
                isinstance(value, list)
                and value
                and all(isinstance(v, int | float) and math.isfinite(v) for v in value)
            ):
                raise ValueError(
                    f"LTI law file {str(p)!r}: '{key}' must be a non-empty list of finite "
                    f"numbers (coefficients in powers of z^-1), got {value!r}"
                )
            coefficients.append(tuple(float(v) for v in value))
        return cls("lti", num=coefficients[0], den=coefficients[1])

    def with_gains(
        self, K: float | None = None, B: float | None = None, f0: Any = ..., n: int | None = None
    ) -> LawSpec:
        """This law with some gains replaced (``f0=None`` means no filter)."""
        if not self.has_gains:
            raise ValueError(
                "an LTI law has no gains K, B, f0, n to set: its Q(z) is given by num/den; "
                "use --law spring-damper or wall for experiments that vary K"
            )
        return LawSpec(
            self.kind,
            self.K if K is None else float(K),
            self.B if B is None else float(B),
            self.f0 if f0 is ... else (None if f0 is None else float(f0)),
            self.n if n is None else int(n),
            self.wall_position,
        )

    def build(self, T: float) -> Any:
        """The law object at sample period ``T`` [s] (k = 0: the device's delay is the plant's)."""
        if self.kind == "lti":
            return LtiLaw.from_tf(list(self.num), list(self.den))
        args = dict(K=float(self.K), B=float(self.B), f0=float(self.f0 or 0.0), n=int(self.n))
        if self.kind == "wall":
            return VirtualWall(**args, k=0, T=float(T), wall_position=float(self.wall_position))
        return SpringDamperLaw(**args, k=0, T=float(T))

    def q(self, model: Any) -> Any:
        """Q(z) of the law on ``model`` (the wall's inside the wall), for the analysis."""
        if self.kind == "lti":
            return lti_q(list(self.num), list(self.den), model.T)
        f0 = self.f0 if self.has_velocity_filter else None
        n = self.n if self.has_velocity_filter else 0
        return spring_damper_q(self.K, self.B, f0, n, model.delay_samples(), model.T)

    def describe(self) -> str:
        """One line: the family and its parameters."""
        if self.kind == "lti":
            return f"lti num={list(self.num)} den={list(self.den)}"
        f0 = "-" if self.f0 is None else f"{self.f0:g} Hz"
        text = f"{self.kind} K={self.K:g} N/m B={self.B:g} Ns/m f0={f0} n={self.n}"
        return text + (f" wall at {self.wall_position:g} m" if self.kind == "wall" else "")
