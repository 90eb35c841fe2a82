"""Warnings and errors raised by the analysis when numbers cannot be trusted."""

from __future__ import annotations

__all__ = ["BoundaryPrecisionError", "NumericalPrecisionWarning"]


class NumericalPrecisionWarning(RuntimeWarning):
    """Double precision is close to its limit for this configuration.

    Emitted when a self-check of a boundary (a root check just inside and just
    outside, or a residual) is only marginally satisfied. The value returned is
    still the best double-precision estimate; compare with a high-precision
    reference before relying on more than a few digits.
    """


class BoundaryPrecisionError(ArithmeticError):
    """A boundary failed its own verification in double precision.

    Raised instead of returning a stability or quantization boundary that the
    root check contradicts, e.g. the loop is found unstable just below the
    computed K_max. The message names the configuration and the residual.
    """
