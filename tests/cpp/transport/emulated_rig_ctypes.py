"""The emulated hidraw rig from Python: ctypes over an ``hr_emu_rig_*`` library.

The Python tests that drive ``hid://`` end to end (tests/cpp/loop/hid_laws.py,
tests/cpp/experiments/hid_experiments.py,
tests/cpp/firmware_avr/avr_hid_experiments.py) run under umockdev-wrapper and
load the library named by ``HAPTICRIG_EMULATED_RIG_LIB`` into the interpreter,
in the same process as hidapi: ``hr_emulated_rig_c``
(tests/cpp/experiments/emulated_rig_c.cc, the reference firmware logic on the
simulator's Plant) or ``hr_emulated_avr_rig_c``
(tests/cpp/firmware_avr/avr_rig_c.cc, the compiled ATmega32u4 firmware on
simavr with the plant at its pins). Both export the same C interface; this
class is its one Python wrapper. A test imports it with
``sys.path.insert(0, <tests/cpp/transport>)``.

A lockstep rig sends its first STATE when started, and the host discards what
came before it opened the node, so the rig is created before the host opens
the device (:meth:`EmulatedRig.create`, the ``before_open`` hook of
:class:`hapticrig.experiments.TrialSettings` and of :func:`hapticrig.identify.identify`)
and started once it has configured it (:meth:`EmulatedRig.start`, the
``after_configure`` hook, or ``run_law``'s ``before_run``).
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

__all__ = ["EmulatedRig"]


class EmulatedRig:
    """One emulated rig at a time behind ``/dev/hidraw0`` (``hid://1209:4852/EMU0001``).

    Parameters
    ----------
    model_path : str
        Device model file of the plant behind the encoder (m [kg], b [Ns/m],
        c [N], Δ [m], T [s], t_d [s]).
    x0_m : float
        Where the handle starts [m].
    create : str
        The library's constructor: ``"hr_emu_rig_create"`` (lockstep, STATE 0
        when started) or ``"hr_emu_rig_create_free_running"``.
    library : str, optional
        Path of the library; default ``$HAPTICRIG_EMULATED_RIG_LIB``.

    Attributes
    ----------
    descriptions : list of dict
        The device descriptions the host gave :meth:`start`, one per rig.
    ticks : list of int
        Plant periods each closed rig ran.
    cycles : list of (float, float, float)
        Per closed rig on the simulated MCU (the AVR library only): tick
        processing cycles mean and max, and the CPU's busy fraction.
    unanswered : list of int
        Per closed rig: commands delivered but not answered (a lockstep rig
        leaves a command computed from an older STATE unanswered).
    """

    def __init__(
        self,
        model_path: str,
        x0_m: float = 0.0,
        create: str = "hr_emu_rig_create",
        library: str | None = None,
    ) -> None:
        lib = ctypes.CDLL(library or os.environ["HAPTICRIG_EMULATED_RIG_LIB"])
        self._create = getattr(lib, create)
        self._create.restype = ctypes.c_void_p
        self._create.argtypes = [ctypes.c_char_p, ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
        for name in ("hr_emu_rig_start", "hr_emu_rig_destroy"):
            getattr(lib, name).argtypes = [ctypes.c_void_p]
        lib.hr_emu_rig_ticks.argtypes = [ctypes.c_void_p]
        lib.hr_emu_rig_ticks.restype = ctypes.c_uint
        self._cycles = getattr(lib, "hr_emu_rig_cycles", None)
        if self._cycles is not None:
            d = ctypes.POINTER(ctypes.c_double)
            self._cycles.argtypes = [ctypes.c_void_p, d, d, d]
        self._unanswered = getattr(lib, "hr_emu_rig_commands_unanswered", None)
        if self._unanswered is not None:
            self._unanswered.argtypes = [ctypes.c_void_p]
            self._unanswered.restype = ctypes.c_uint
        self._lib = lib
        self._model = model_path.encode()
        self._x0_m = float(x0_m)
        self._rig: int | None = None
        self.descriptions: list[dict[str, Any]] = []
        self.ticks: list[int] = []
        self.cycles: list[tuple[float, float, float]] = []
        self.unanswered: list[int] = []

    def create(self) -> None:
        """A fresh rig at rest at ``x0_m`` on the testbed (the previous one is closed)."""
        self.close()
        error = ctypes.create_string_buffer(512)
        rig = self._create(self._model, self._x0_m, error, len(error))
        if not rig:
            raise RuntimeError(f"emulated rig: {error.value.decode()}")
        self._rig = rig

    def start(self, description: dict[str, Any] | None = None) -> dict[str, Any]:
        """Start the rig: the host has opened and configured it (``description``).

        Returns an empty dict, so it can be ``run_law``'s ``before_run``.
        """
        if self._rig is None:
            raise RuntimeError("emulated rig: start() before create()")
        self.descriptions.append(dict(description or {}))
        self._lib.hr_emu_rig_start(self._rig)
        return {}

    before_open = create

    def after_configure(self, description: dict[str, Any]) -> None:
        """The ``after_configure`` hook: :meth:`start`."""
        self.start(description)

    def close(self) -> None:
        """Take the rig off the testbed, keeping its figures."""
        if self._rig is None:
            return
        self.ticks.append(int(self._lib.hr_emu_rig_ticks(self._rig)))
        if self._cycles is not None:
            mean, peak, busy = ctypes.c_double(), ctypes.c_double(), ctypes.c_double()
            self._cycles(self._rig, mean, peak, busy)
            self.cycles.append((mean.value, peak.value, busy.value))
        if self._unanswered is not None:
            self.unanswered.append(int(self._unanswered(self._rig)))
        self._lib.hr_emu_rig_destroy(self._rig)
        self._rig = None
