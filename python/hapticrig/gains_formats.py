"""The safe-gains envelope written for the frameworks labs render with.

``hapticrig export-gains --format json|chai3d|ros2`` writes the envelope of
:mod:`hapticrig.envelope` (``json``, the file ``hapticrig run --gains`` enforces) or
one of two framework files derived from it:

- ``chai3d``: a C++ snippet for CHAI3D 3.x that sets the device specification
  ``m_specifications.m_maxLinearStiffness`` [N/m] and ``m_maxLinearDamping``
  [N/(m/s)] (members of ``chai3d::cHapticDeviceInfo``, held by
  ``cGenericHapticDevice``), to be pasted into the constructor of the device class;
- ``ros2``: a ROS 2 parameter file (``/**: ros__parameters:``) with a ros2_control
  ``joint_limits`` entry for the joint (effort limit = the model's force limit) and
  the envelope under ``hapticrig.envelope`` (the limits, the filter they assume and
  every region as parallel arrays, since ROS parameters hold no list of maps).

Both set the envelope's recommended gains as the maxima: stiffness ``K_max`` (the
largest K the envelope allows at the recommended damping and filter) and damping
``B_max`` (the recommended damping), and list the damping bands of that filter
with the stiffness each allows (a region such as B1 allows less stiffness, or
none, at low damping, so K_max holds at B_max, not at every smaller B; see
:func:`framework_limits`). A framework's own velocity filter differs (CHAI3D
differentiates the position over a 15 ms window, ``m_linearVelocityWindowSize``);
the limits hold only for the filter named in the file, which therefore says so.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .envelope import check_gains, save_envelope

__all__ = [
    "FORMATS",
    "FrameworkLimits",
    "chai3d_snippet",
    "framework_limits",
    "ros2_parameters",
    "write_gains",
]

FORMATS = ("json", "chai3d", "ros2")


@dataclass(frozen=True)
class FrameworkLimits:
    """The maxima a framework may use, the filter they assume, and the damping bands.

    Attributes
    ----------
    K_max_N_per_m : float
        Largest stiffness the envelope allows at ``B_max`` and the filter [N/m] (the
        recommended K).
    B_max_Ns_per_m : float
        The recommended damping [Ns/m].
    n : int
        Order of the velocity low-pass filter the limits assume (0: no filter).
    f0_Hz : float
        Cut-off of each first-order low-pass filter [Hz] (0 when ``n`` = 0).
    T_s : float
        Sample period of the loop the limits assume [s].
    td_s : float
        Loop delay the limits assume [s].
    max_force_N : float
        The model's force limit [N] (0: none known).
    bands : tuple of (float, float, float)
        ``(B_low, B_high, K_limit)`` [Ns/m, Ns/m, N/m] of every region at this filter,
        sorted by damping: the stiffness allowed for a damping in the band.
    region : str
        Stability/quantization region the envelope was exported for.
    margin : float
        Fraction of the predicted limit the envelope allows.
    model_name, model_hash, criterion : str
        Which device model the envelope is for, and the prediction behind it.
    """

    K_max_N_per_m: float
    B_max_Ns_per_m: float
    n: int
    f0_Hz: float
    T_s: float
    td_s: float
    max_force_N: float
    bands: tuple[tuple[float, float, float], ...]
    region: str
    margin: float
    model_name: str
    model_hash: str
    criterion: str

    def __iter__(self):
        return iter((self.K_max_N_per_m, self.B_max_Ns_per_m, self.n, self.f0_Hz))


def framework_limits(envelope: dict[str, Any]) -> FrameworkLimits:
    """The maxima ``K_max`` at ``B_max`` of ``envelope``'s recommended gains, and its bands.

    ``K_max`` is the stiffness limit :func:`hapticrig.envelope.check_gains` gives at
    the recommended damping and filter, so ``(K_max, B_max, f0, n)`` is inside and
    any stiffer K at that damping is refused.

    Parameters
    ----------
    envelope : dict
        An envelope with its ``recommended`` member, as
        :func:`hapticrig.demo.export_region_envelope` returns it.

    Raises
    ------
    ValueError
        If the envelope has no recommended gains, or they are outside it.
    """
    rec = envelope.get("recommended")
    if not isinstance(rec, dict):
        raise ValueError(
            "the envelope has no 'recommended' gains; build it with `hapticrig export-gains` "
            "(hapticrig.demo.export_region_envelope), which picks the filter the limits assume"
        )
    n = int(rec["n"])
    f0 = float(rec["f0_Hz"])
    b_max = float(rec["B_Ns_per_m"])
    check = check_gains(envelope, 0.0, b_max, f0, n)
    if check.limit_K_N_per_m is None:
        raise ValueError(
            f"the recommended gains (B = {b_max:.6g} Ns/m, f0 = {f0:.6g} Hz, n = {n}) are "
            f"outside the envelope: {'; '.join(check.violations)}; re-export it"
        )
    bands = tuple(
        sorted(
            (float(r["B_Ns_per_m"][0]), float(r["B_Ns_per_m"][1]), float(r["K_N_per_m"][1]))
            for r in envelope["regions"]
            if r["n"] == n and r["f0_Hz"][0] <= f0 <= r["f0_Hz"][1]
        )
    )
    model = envelope["device_model"]
    return FrameworkLimits(
        K_max_N_per_m=float(check.limit_K_N_per_m),
        B_max_Ns_per_m=b_max,
        n=n,
        f0_Hz=f0,
        T_s=float(model.get("T_s", 0.0)),
        td_s=float(model.get("td_s", 0.0)),
        max_force_N=float(model.get("max_force_N", 0.0)),
        bands=bands,
        region=str(rec.get("region", "")),
        margin=float(envelope.get("margin", 0.0)),
        model_name=str(model.get("name", "")),
        model_hash=str(envelope["model_hash"]),
        criterion=str(envelope.get("criterion", "")),
    )


def _num(x: float) -> str:
    """A float as the shortest text that reads back to the same double (C++ and YAML)."""
    text = repr(float(x))
    return text if ("." in text or "e" in text or "inf" in text or "nan" in text) else text + ".0"


def _filter_text(lim: FrameworkLimits) -> str:
    if lim.n == 0:
        return "no velocity filter (n = 0, B = 0: a pure spring)"
    return (
        f"v_hat = H(z)^{lim.n} D(z) x_hat with D(z) = (z - 1)/(T z) (backward difference) and "
        f"H(z) = (1 - a) z/(z - a), a = exp(-2 pi f0 T): {lim.n} first-order low-pass "
        f"filter{'s' if lim.n > 1 else ''} at f0 = {lim.f0_Hz:.6g} Hz"
    )


def _provenance_lines(lim: FrameworkLimits) -> list[str]:
    return [
        f"model '{lim.model_name}' ({lim.model_hash}), region {lim.region}, margin {lim.margin:g}",
        f"criterion: {lim.criterion}",
        f"sample period T = {lim.T_s:.6g} s ({1.0 / lim.T_s:.6g} Hz loop), "
        f"loop delay td = {lim.td_s:.6g} s"
        if lim.T_s > 0
        else f"loop delay td = {lim.td_s:.6g} s",
    ]


def chai3d_snippet(envelope: dict[str, Any]) -> str:
    """The CHAI3D C++ snippet of the envelope's limits (see the module docstring)."""
    lim = framework_limits(envelope)
    head = [
        "// hapticrig safe-gains limits for CHAI3D 3.x (hapticrig export-gains --format chai3d)",
        *(f"// {line}" for line in _provenance_lines(lim)),
        "//",
        "// Filter these limits assume (paper Eq. 15, F = -[K + B H(z)^n D(z)] x_hat):",
        f"//   {_filter_text(lim)}.",
        "// CHAI3D's own velocity estimate differs: cGenericHapticDevice differentiates the",
        "// position over a window (m_linearVelocityWindowSize, 0.015 s by default). A damping",
        "// term rendered with another filter has another stability limit: render B with the",
        "// filter above, or re-export the envelope for the filter you use.",
        "//",
        f"// K_max = {lim.K_max_N_per_m:.6g} N/m is the envelope's limit at B_max = "
        f"{lim.B_max_Ns_per_m:.6g} Ns/m; other",
        "// dampings at this filter allow (B band [Ns/m] -> largest K [N/m]):",
        *(f"//   [{lo:.6g}, {hi:.6g}] -> {k:.6g}" for lo, hi, k in lim.bands),
        "// Paste into the constructor of your cGenericHapticDevice subclass, after its own",
        "// specification (m_specifications is a protected cHapticDeviceInfo member); tools",
        "// then scale material stiffness by getSpecifications().m_maxLinearStiffness.",
    ]
    body = [
        f"m_specifications.m_maxLinearStiffness = {_num(lim.K_max_N_per_m)};  // [N/m]",
        f"m_specifications.m_maxLinearDamping = {_num(lim.B_max_Ns_per_m)};  // [N/(m/s)]",
    ]
    if lim.max_force_N > 0:
        body.append(
            f"// the model's force limit: m_specifications.m_maxLinearForce = "
            f"{_num(lim.max_force_N)};  // [N]"
        )
    return "\n".join(head + body) + "\n"


def _yaml_str(text: str) -> str:
    """A YAML double-quoted scalar (JSON strings are valid YAML)."""
    return json.dumps(text)


def _yaml_list(values: list[Any]) -> str:
    return "[" + ", ".join(_num(v) if isinstance(v, float) else str(v) for v in values) + "]"


def ros2_parameters(envelope: dict[str, Any], *, joint: str = "x") -> str:
    """The ROS 2 parameter file of the envelope's limits (see the module docstring).

    Parameters
    ----------
    envelope : dict
        The envelope with its ``recommended`` member.
    joint : str
        Name of the device's joint in the ros2_control description (default ``x``).
    """
    if not joint or any(c in joint for c in ":#{}[],&*!|>'\"%@`\n") or joint.strip() != joint:
        raise ValueError(
            f"joint name {joint!r} must be a plain YAML key (letters, digits, '_', '.', '-')"
        )
    lim = framework_limits(envelope)
    regions = envelope["regions"]
    lines = [
        "# hapticrig safe-gains limits as ROS 2 parameters (hapticrig export-gains --format ros2)",
        *(f"# {line}" for line in _provenance_lines(lim)),
        "# Filter the limits assume (paper Eq. 15, F = -[K + B H(z)^n D(z)] x_hat):",
        f"#   {_filter_text(lim)}.",
        "# max_stiffness is the envelope's limit at max_damping; bands lists the stiffness",
        "# other dampings allow at this filter (a lower damping may allow less).",
        "# Load with: ros2 run PKG NODE --ros-args --params-file FILE (or a launch file's",
        "# parameters=[FILE]); '/**' applies it to every node; joint_limits is read by",
        "# ros2_control's joint_limits::get_joint_limits(joint, node, limits).",
        "/**:",
        "  ros__parameters:",
        "    joint_limits:",
        f"      {joint}:",
        f"        has_effort_limits: {'true' if lim.max_force_N > 0 else 'false'}",
        f"        max_effort: {_num(lim.max_force_N)}  # [N]",
        "    hapticrig:",
        "      envelope:",
        f"        schema: {_yaml_str(envelope['schema'])}",
        f"        model_name: {_yaml_str(lim.model_name)}",
        f"        model_hash: {_yaml_str(lim.model_hash)}",
        f"        region: {_yaml_str(lim.region)}",
        f"        margin: {_num(lim.margin)}",
        f"        max_stiffness_N_per_m: {_num(lim.K_max_N_per_m)}",
        f"        max_damping_Ns_per_m: {_num(lim.B_max_Ns_per_m)}",
        f"        filter_order: {lim.n}",
        f"        filter_cutoff_Hz: {_num(lim.f0_Hz)}",
        f"        sample_period_s: {_num(lim.T_s)}",
        f"        delay_s: {_num(lim.td_s)}",
        "        bands:  # at this filter: damping band -> largest stiffness, parallel arrays",
        f"          B_min_Ns_per_m: {_yaml_list([b[0] for b in lim.bands])}",
        f"          B_max_Ns_per_m: {_yaml_list([b[1] for b in lim.bands])}",
        f"          K_max_N_per_m: {_yaml_list([b[2] for b in lim.bands])}",
        "        regions:  # one entry per region, parallel arrays",
        f"          n: {_yaml_list([int(r['n']) for r in regions])}",
        f"          f0_min_Hz: {_yaml_list([float(r['f0_Hz'][0]) for r in regions])}",
        f"          f0_max_Hz: {_yaml_list([float(r['f0_Hz'][1]) for r in regions])}",
        f"          B_min_Ns_per_m: {_yaml_list([float(r['B_Ns_per_m'][0]) for r in regions])}",
        f"          B_max_Ns_per_m: {_yaml_list([float(r['B_Ns_per_m'][1]) for r in regions])}",
        f"          K_max_N_per_m: {_yaml_list([float(r['K_N_per_m'][1]) for r in regions])}",
    ]
    return "\n".join(lines) + "\n"


def write_gains(
    envelope: dict[str, Any],
    path: str | os.PathLike[str],
    fmt: str = "json",
    *,
    joint: str = "x",
) -> Path:
    """Write ``envelope`` at ``path`` in format ``fmt`` (one of :data:`FORMATS`).

    Parameters
    ----------
    envelope : dict
        The envelope (``json``); ``chai3d`` and ``ros2`` also need its ``recommended``.
    path : path-like
        File to write.
    fmt : {"json", "chai3d", "ros2"}
    joint : str
        Joint name of the ``ros2`` file.

    Returns
    -------
    Path
        The written file.
    """
    if fmt not in FORMATS:
        raise ValueError(f"gains format {fmt!r} is not one of {', '.join(FORMATS)}")
    out = Path(path)
    if fmt == "json":
        save_envelope(envelope, out)
    elif fmt == "chai3d":
        out.write_text(chai3d_snippet(envelope))
    else:
        out.write_text(ros2_parameters(envelope, joint=joint))
    return out
