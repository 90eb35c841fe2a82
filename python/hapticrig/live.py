"""Watch the real-time loop live in Foxglove (``--live`` on run, validate, identify).

The stream never touches the real-time thread: it tails the crash-safe log file
the loop's writer thread already produces (:mod:`hapticrig.logfile`; the writer
flushes every ``flush_interval_s``, 10 ms by default) on a thread of its own, at
nice + 10 (as are the SDK's server threads, started from it), and serves what it
reads over the Foxglove WebSocket protocol with the Foxglove SDK (``foxglove-sdk``;
subprotocol ``foxglove.sdk.v1``). Foxglove (desktop or web)
connects to ``ws://localhost:8765``; ``rig/foxglove/hapticrig-live.json`` is a
layout with the plots.

Channels (JSON encoding, JSON Schema):

``/hapticrig/tick``
    The log records, decimated on the tick index to ``--live-rate`` (default
    200 Hz; 0 = every tick): every record field exactly as logged (the same
    message as ``hapticrig log export --format mcap``; NaN becomes null), plus
    ``t_s`` (host time since the run's start [s]) and ``flag`` (each loop flag by
    name, true/false). Log time = the run's UTC start + host time.
``/hapticrig/loop_stats``
    Once a second, over the records of that second: period mean / standard
    deviation (jitter) / max, overruns (tick-index gaps, in the window and in
    total), tick compute time mean / max (the loop's own latency), and the
    stream's own counters (sent, dropped, lag behind the loop).
``/hapticrig/gains``
    Once a second: K, B, f0, n of the run and the envelope's limit for them.
``/hapticrig/events``
    ``foxglove.Log`` messages: a log started, a safety flag raised (instability,
    velocity brake, saturation, read/write errors, stopping), the run's end
    (reason and message from the log summary), and a refused run (the error).

Slow viewers: each poll publishes at most ``max_lag_s * rate`` decimated records
(the newest); older ones are dropped and counted (``stream_dropped``), so the
stream falls behind by a bounded amount and the loop never waits for it. The SDK
also drops the oldest queued message of a client whose socket is full
(``message_backlog_size``).

Unpaced runs: a lockstep ``sim://`` run finishes faster than a viewer connects.
``--live-wait S`` holds the run (before the device is opened) until a client
subscribes to a channel, or S seconds pass; with ``--clock host`` a
``sim://`` run is paced in real time and is watched as it happens; a lockstep run
(``identify`` and ``validate`` on ``sim://``) is streamed as fast as it is
written, its excess dropped and counted as above. After the run the stream sends
the rest of the log, the final statistics and the end event, then closes.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .logfile import LogFormatError, _check_layout, _json_schema, read_header, record_dtype
from .logfile import verify_checksums as _verify

__all__ = [
    "EVENTS_TOPIC",
    "GAINS_TOPIC",
    "STATS_TOPIC",
    "TICK_TOPIC",
    "LiveOptions",
    "LiveStream",
    "LiveViewError",
    "add_live_arguments",
    "live_options",
    "live_view",
    "with_live_view",
]

TICK_TOPIC = "/hapticrig/tick"
STATS_TOPIC = "/hapticrig/loop_stats"
GAINS_TOPIC = "/hapticrig/gains"
EVENTS_TOPIC = "/hapticrig/events"

# Flags reported as events, with their foxglove.Log level (2 info, 3 warning, 4 error).
_EVENT_FLAGS = {
    "instability": 4,
    "read_error": 4,
    "write_error": 4,
    "velocity_brake": 3,
    "saturated": 3,
    "stopping": 2,
}


@dataclass(frozen=True)
class LiveOptions:
    """How the live stream runs (units in the names; defaults stated).

    Attributes
    ----------
    port : int
        WebSocket port (8765); 0 picks a free one (printed).
    host : str
        Interface to listen on ("127.0.0.1"; "0.0.0.0" for other machines).
    rate_hz : float
        Rate of ``/hapticrig/tick`` [Hz] (200): every ``round(loop rate / rate_hz)``-th
        tick; 0 sends every tick.
    wait_s : float
        Hold the run until a client subscribes to one of the channels, at most this
        long [s] (0: do not wait). (``/hapticrig/tick`` is advertised once the log's
        header is on disk, so a client subscribes to it as soon as it appears.)
    max_lag_s : float
        Largest backlog the stream publishes in one poll, in seconds of stream at
        ``rate_hz`` (0.25); older samples are dropped and counted.
    poll_s : float
        Period at which the log file is read [s] (0.02, twice the writer's flush period).
    """

    port: int = 8765
    host: str = "127.0.0.1"
    rate_hz: float = 200.0
    wait_s: float = 0.0
    max_lag_s: float = 0.25
    poll_s: float = 0.02

    def __post_init__(self) -> None:
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ValueError(f"--live-port must be 0..65535, got {self.port!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz >= 0):
            raise ValueError(
                f"--live-rate must be a rate >= 0 Hz (0: every tick), got {self.rate_hz}"
            )
        if not (math.isfinite(self.wait_s) and self.wait_s >= 0):
            raise ValueError(f"--live-wait must be >= 0 s, got {self.wait_s}")
        if not (self.max_lag_s > 0 and self.poll_s > 0):
            raise ValueError(
                f"max_lag_s and poll_s must be > 0 s, got {self.max_lag_s}, {self.poll_s}"
            )


_LOG_SCHEMA = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}


def _number(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


class LiveViewError(ValueError):
    """The live view cannot start (the port is taken, the Foxglove SDK is missing)."""


class _Listener:
    """Foxglove server listener: notes when a client first subscribes to a channel."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.events_subscribed = threading.Event()
        self.tick_subscribed = threading.Event()
        self.subscriptions = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.subscriptions += 1
        self.subscribed.set()
        if channel.topic == EVENTS_TOPIC:
            self.events_subscribed.set()
        if channel.topic == TICK_TOPIC:
            self.tick_subscribed.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        pass


class LiveStream:
    """Serve the log(s) at ``source`` over the Foxglove WebSocket protocol while written.

    Parameters
    ----------
    source : path-like
        A log file (waited for until the loop creates it) or a directory whose
        ``*.hrlog`` files are streamed one after the other in the order they appear.
    options : LiveOptions, optional
    name : str
        Server name shown by Foxglove.

    Attributes
    ----------
    sent : int
        ``/hapticrig/tick`` messages published.
    dropped : int
        Decimated samples not published because the stream was behind.
    corrupt : int
        Records skipped for a bad checksum.
    cpu_s : float
        CPU time of the stream's thread once it has finished [s] (the SDK's own
        threads not included).
    port : int
        The port the server listens on.
    """

    def __init__(
        self,
        source: str | os.PathLike[str],
        options: LiveOptions | None = None,
        *,
        name: str = "hapticrig",
    ) -> None:
        try:
            import foxglove
        except ImportError as exc:
            raise LiveViewError(
                "--live needs the Foxglove SDK: pip install 'hapticrig[live]' "
                "(or pip install foxglove-sdk)"
            ) from exc

        self.source = Path(source)
        self.options = options or LiveOptions()
        self.sent = 0
        self.dropped = 0
        self.corrupt = 0
        self.cpu_s = 0.0
        self._fg = foxglove
        self._name = name
        self._listener = _Listener()
        self._tick: Any = None
        self._server: Any = None
        self._stop = threading.Event()
        self._go = threading.Event()
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="hapticrig-live", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._start_error is not None:
            raise LiveViewError(
                f"cannot serve the live view on {self.options.host}:{self.options.port}: "
                f"{self._start_error}; pass another --live-port (0 picks a free one)"
            ) from self._start_error
        self.port = int(self._server.port)

    # -- public ---------------------------------------------------------------------
    @property
    def url(self) -> str:
        """``ws://HOST:PORT`` of the server."""
        return f"ws://{self.options.host}:{self.port}"

    def start(self) -> None:
        """Start following the log (returns at once)."""
        self._go.set()

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        """Block until a client subscribes to a channel or ``timeout_s`` passes [s].

        A client subscribes to several channels one after the other: after the first,
        this waits up to 0.5 s more for ``/hapticrig/events``, so the events of the
        run's start reach a client that asked for them."""
        if not self._listener.subscribed.wait(timeout_s):
            return False
        self._listener.events_subscribed.wait(0.5)
        return True

    def event(self, message: str, level: int = 2, *, unix_ns: int | None = None) -> None:
        """Publish one ``foxglove.Log`` message on ``/hapticrig/events``."""
        t = time.time_ns() if unix_ns is None else int(unix_ns)
        msg = {
            "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
            "level": int(level),
            "message": message,
            "name": "hapticrig",
            "file": "",
            "line": 0,
        }
        self._events.log(msg, log_time=t)

    def close(self, *, drain_timeout_s: float = 5.0, linger_s: float = 0.3) -> None:
        """Send the rest of the log, the last statistics and end event, then stop.

        Parameters
        ----------
        drain_timeout_s : float
            Longest time spent sending what is left of the log [s].
        linger_s : float
            Pause before the server stops, so queued messages reach the clients [s].
        """
        self._stop.set()
        self._go.set()
        self._thread.join(drain_timeout_s)
        time.sleep(linger_s)
        self._server.stop()
        if self._error is not None:
            print(f"hapticrig: live view stopped early: {self._error!r}", file=sys.stderr)

    # -- internals ------------------------------------------------------------------
    def _channel(self, topic: str, schema: dict[str, Any] | None, name: str) -> Any:
        data = json.dumps(schema or {"title": name, "type": "object"}).encode()
        return self._fg.Channel(
            topic,
            schema=self._fg.Schema(name=name, encoding="jsonschema", data=data),
            message_encoding="json",
            context=self._context,
        )

    def _next_log(self, done: set[Path]) -> Path | None:
        if self.source.is_dir():
            logs = [p for p in self.source.glob("*.hrlog") if p not in done]
            return min(logs, key=lambda p: (p.stat().st_mtime_ns, p.name)) if logs else None
        if self.source in done or not self.source.exists():
            return None
        return self.source

    def _main(self) -> None:
        """The stream's thread: nice + 10, then the server (whose threads inherit it)."""
        _lower_priority()
        try:
            self._context = self._fg.Context()
            self._server = self._fg.start_server(
                name=self._name,
                host=self.options.host,
                port=self.options.port,
                server_listener=self._listener,
                context=self._context,
            )
            self._events = self._channel(EVENTS_TOPIC, _LOG_SCHEMA, "foxglove.Log")
            self._stats = self._channel(STATS_TOPIC, None, "hapticrig.LoopStats")
            self._gains = self._channel(GAINS_TOPIC, None, "hapticrig.Gains")
        except Exception as exc:  # noqa: BLE001 -- the SDK raises its own type for a busy port
            self._start_error = exc
            return
        finally:
            self._ready.set()
        self._go.wait()
        self._run()
        self.cpu_s = time.thread_time()

    def _run(self) -> None:
        try:
            done: set[Path] = set()
            while True:
                path = self._next_log(done)
                if path is None:
                    if self._stop.is_set():
                        # the run is over: one last look for a log written at the very end
                        path = self._next_log(done)
                        if path is None:
                            return
                    else:
                        time.sleep(self.options.poll_s)
                        continue
                self._follow(path)
                done.add(path)
        except BaseException as exc:  # noqa: BLE001 -- reported at close, never raised into the run
            self._error = exc

    def _header(self, path: Path) -> dict[str, Any] | None:
        """The log's header once the writer has put it on disk (None until then)."""
        try:
            header = read_header(path)
            _check_layout(header, path)
            return header
        except (LogFormatError, OSError, ValueError):
            return None

    def _follow(self, path: Path) -> None:
        """Stream one log until the run is over and its last record has been sent."""
        header = None
        while header is None:
            header = self._header(path)
            if header is None:
                if self._stop.is_set():
                    return
                time.sleep(self.options.poll_s)
        dt = record_dtype(header)
        size = dt.itemsize
        h_bytes = int(header["header_bytes"])
        loop = header.get("loop") or {}
        rate = float(loop.get("rate_hz") or 0.0)
        decimate = 1
        if self.options.rate_hz > 0 and rate > 0:
            decimate = max(1, round(rate / self.options.rate_hz))
        stream_hz = rate / decimate if rate > 0 else self.options.rate_hz or 1000.0
        max_batch = max(1, math.ceil(self.options.max_lag_s * stream_hz))
        origin = int((header.get("time_origin") or {}).get("unix_ns", 0))
        flags = {k: int(v) for k, v in (header.get("flags") or {}).items()}
        if self._tick is None:
            self._tick = self._channel(TICK_TOPIC, _tick_schema(header), "hapticrig.Tick")
            if self._listener.subscriptions:
                # a client is watching: give it time to subscribe to the new channel (on a
                # loaded machine its subscribe message can take seconds to be handled)
                self._listener.tick_subscribed.wait(10.0)
        gains = _gains_message(header)
        self.event(
            f"log {path.name}: {gains['summary']}, loop {rate:g} Hz "
            f"({loop.get('clock', '?')} clock), streaming every {decimate} tick(s)",
            unix_ns=origin or None,
        )
        stats = _Stats(rate)
        previous_flags = 0
        next_report = time.monotonic()
        position = 0  # records consumed
        with path.open("rb") as f:
            while True:
                finished = self._stop.is_set()
                count = max(os.fstat(f.fileno()).st_size - h_bytes, 0) // size
                if count > position:
                    f.seek(h_bytes + position * size)
                    raw = f.read((count - position) * size)
                    count = position + len(raw) // size
                    records = np.frombuffer(raw[: (count - position) * size], dtype=dt)
                    position = count
                    good = _verify(records)
                    self.corrupt += int(np.count_nonzero(~good))
                    records = records[good]
                    if records.size:
                        previous_flags = self._flag_events(records, flags, previous_flags, origin)
                        stats.add(records)
                        self._publish_ticks(records, decimate, max_batch, origin, flags)
                now = time.monotonic()
                if now >= next_report or (finished and count <= position):
                    self._publish_stats(stats, origin, gains)
                    next_report = now + 1.0
                if finished and count <= position:
                    break
                if not finished and self.source.is_dir() and self._newer_log(path):
                    # the next trial has started: this log is complete
                    if self._header_summary(path) is not None:
                        self._publish_stats(stats, origin, gains)
                        break
                time.sleep(self.options.poll_s)
        summary = self._header_summary(path)
        if summary is not None:
            reason = summary.get("reason", "?")
            level = 2 if reason in ("completed", "stop requested") else 4
            self.event(
                f"run ended ({path.name}): {reason}: {summary.get('message', '')} "
                f"[{summary.get('ticks', '?')} ticks, {summary.get('overruns', '?')} overruns; "
                f"live stream sent {self.sent}, dropped {self.dropped}]",
                level,
            )

    def _newer_log(self, path: Path) -> bool:
        mtime = path.stat().st_mtime_ns
        return any(p != path and p.stat().st_mtime_ns >= mtime for p in self.source.glob("*.hrlog"))

    def _header_summary(self, path: Path) -> dict[str, Any] | None:
        header = self._header(path)
        return None if header is None else header.get("summary")

    def _publish_ticks(
        self,
        records: np.ndarray,
        decimate: int,
        max_batch: int,
        origin: int,
        flags: dict[str, int],
    ) -> None:
        picked = records[records["tick"] % np.uint64(decimate) == 0]
        if picked.size > max_batch:
            self.dropped += int(picked.size - max_batch)
            picked = picked[-max_batch:]
        names = list(records.dtype.names or ())
        columns = {n: picked[n].tolist() for n in names}
        for i in range(picked.size):
            msg: dict[str, Any] = {n: _number(columns[n][i]) for n in names}
            msg["t_s"] = msg["host_time_ns"] * 1e-9
            msg["flag"] = {k: bool(msg["flags"] & bit) for k, bit in flags.items()}
            self._tick.log(msg, log_time=origin + int(msg["host_time_ns"]))
            self.sent += 1

    def _flag_events(
        self, records: np.ndarray, flags: dict[str, int], previous: int, origin: int
    ) -> int:
        f = records["flags"].astype(np.uint32)
        before = np.concatenate(([np.uint32(previous)], f[:-1]))
        rose = f & ~before  # the bits that turned on at each record
        any_rose = int(np.bitwise_or.reduce(rose))
        for name, level in _EVENT_FLAGS.items():
            bit = flags.get(name)
            if bit is None or not any_rose & bit:
                continue
            rising = np.flatnonzero(rose & bit)
            if rising.size:
                first = records[rising[0]]
                t_s = int(first["host_time_ns"]) * 1e-9
                more = f" (+{rising.size - 1} more)" if rising.size > 1 else ""
                self.event(
                    f"{name} at t = {t_s:.4f} s, tick {int(first['tick'])}{more}",
                    level,
                    unix_ns=origin + int(first["host_time_ns"]) if origin else None,
                )
        return int(f[-1])

    def _publish_stats(self, stats: _Stats, origin: int, gains: dict[str, Any]) -> None:
        msg = stats.flush()
        lag = None
        if origin and stats.last_host_ns is not None:
            lag = (time.time_ns() - origin - stats.last_host_ns) * 1e-9
        msg.update(
            stream_sent=self.sent,
            stream_dropped=self.dropped,
            stream_corrupt=self.corrupt,
            stream_lag_s=lag,
        )
        t = origin + (stats.last_host_ns or 0) if origin else time.time_ns()
        self._stats.log(msg, log_time=t)
        self._gains.log(gains, log_time=t)


def _lower_priority() -> None:
    """Lower the calling thread's priority (Linux: the thread, not the process) by nice 10.

    Threads inherit it, so the SDK's server threads started from here run below the
    loop too; the loop's own thread keeps its priority (or its SCHED_FIFO)."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + 10))
    except (AttributeError, OSError):  # not Linux: the stream runs at normal priority
        pass


def _tick_schema(header: dict[str, Any]) -> dict[str, Any]:
    schema = _json_schema(header)
    schema["properties"]["t_s"] = {"type": "number", "description": "host time [s]"}
    schema["properties"]["flag"] = {
        "type": "object",
        "properties": {k: {"type": "boolean"} for k in (header.get("flags") or {})},
    }
    return schema


def _gains_message(header: dict[str, Any]) -> dict[str, Any]:
    law = header.get("law") or header.get("gains") or {}
    K = law.get("K_N_per_m", law.get("K"))
    B = law.get("B_Ns_per_m", law.get("B"))
    f0 = law.get("f0_Hz", law.get("f0"))
    n = law.get("n")
    env = header.get("envelope") or {}
    msg = {
        "K_N_per_m": K,
        "B_Ns_per_m": B,
        "f0_Hz": f0,
        "n": n,
        "envelope_limit_K_N_per_m": env.get("limit_K_N_per_m"),
        "envelope_region": env.get("region"),
        "inside_envelope": env.get("inside"),
        "unsafe": env.get("unsafe"),
    }

    def fmt(x: Any) -> str:
        return "?" if x is None else f"{x:g}"

    msg["summary"] = f"K = {fmt(K)} N/m, B = {fmt(B)} Ns/m, f0 = {fmt(f0)} Hz, n = {fmt(n)}"
    return msg


class _Stats:
    """Loop statistics of the records seen since the last flush."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self.total_overruns = 0
        self.total_records = 0
        self.last_tick: int | None = None
        self.last_host_ns: int | None = None
        self._t: list[np.ndarray] = []
        self._compute: list[np.ndarray] = []
        self._overruns = 0

    def add(self, records: np.ndarray) -> None:
        ticks = records["tick"].astype(np.int64)
        host = records["host_time_ns"].astype(np.int64)
        if self.last_tick is not None:
            ticks = np.concatenate(([self.last_tick], ticks))
            host = np.concatenate(([self.last_host_ns], host))
        else:
            self._overruns += int(ticks[0])  # deadlines before the first record
        gaps = int(np.sum(np.maximum(np.diff(ticks) - 1, 0)))
        self._overruns += gaps
        self.total_records += int(records.size)
        self.last_tick = int(ticks[-1])
        self.last_host_ns = int(host[-1])
        self._t.append(host)
        self._compute.append(records["compute_ns"].astype(np.int64))

    def flush(self) -> dict[str, Any]:
        periods = np.concatenate([np.diff(t) for t in self._t]) * 1e-9 if self._t else np.zeros(0)
        compute = np.concatenate(self._compute) * 1e-9 if self._compute else np.zeros(0)
        self.total_overruns += self._overruns
        msg = {
            "t_s": None if self.last_host_ns is None else self.last_host_ns * 1e-9,
            "records": self.total_records,
            "records_in_window": int(compute.size),
            "nominal_period_s": 1.0 / self.rate_hz if self.rate_hz > 0 else None,
            "period_mean_s": float(periods.mean()) if periods.size else None,
            "period_jitter_s": float(periods.std()) if periods.size else None,
            "period_max_s": float(periods.max()) if periods.size else None,
            "overruns_in_window": self._overruns,
            "overruns": self.total_overruns,
            "compute_mean_s": float(compute.mean()) if compute.size else None,
            "compute_max_s": float(compute.max()) if compute.size else None,
        }
        self._t, self._compute, self._overruns = [], [], 0
        return msg


# -- the command-line side ---------------------------------------------------------------
def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--live``, ``--live-port``, ``--live-host``, ``--live-rate``, ``--live-wait``."""
    g = parser.add_argument_group("live view (Foxglove)")
    g.add_argument(
        "--live",
        action="store_true",
        help="serve the running loop over the Foxglove WebSocket protocol "
        "(layout: rig/foxglove/hapticrig-live.json)",
    )
    g.add_argument("--live-port", type=int, default=8765, help="port (default 8765; 0: any)")
    g.add_argument(
        "--live-host", default="127.0.0.1", help="interface (default 127.0.0.1; 0.0.0.0: all)"
    )
    g.add_argument(
        "--live-rate",
        type=float,
        default=200.0,
        help="state messages per second [Hz] (default 200; 0: every tick)",
    )
    g.add_argument(
        "--live-wait",
        type=float,
        default=0.0,
        metavar="S",
        help="hold the run until a Foxglove client subscribes, at most S seconds (default 0); "
        "a lockstep sim:// run is over before a client can connect otherwise",
    )


def live_options(args: argparse.Namespace) -> LiveOptions:
    """The :class:`LiveOptions` of parsed ``--live-*`` arguments."""
    return LiveOptions(
        port=args.live_port, host=args.live_host, rate_hz=args.live_rate, wait_s=args.live_wait
    )


@contextlib.contextmanager
def live_view(
    args: argparse.Namespace,
    source: str | os.PathLike[str] | None,
    *,
    directory: bool = False,
) -> Iterator[Any]:
    """Serve the run inside the ``with`` block live when ``args.live`` is set.

    Yields the log path (or directory, with ``directory``) the run must write:
    ``source`` itself, or, when ``source`` is None and ``--live`` is given, a
    temporary one (removed afterwards). Without ``--live`` it yields ``source``
    and does nothing else. An exception raised by the run (e.g. gains refused by
    the envelope) is published as an error event before it propagates.
    """
    if not getattr(args, "live", False):
        yield source
        return
    options = live_options(args)
    with contextlib.ExitStack() as stack:
        if source is None:
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="hapticrig-live-"))
            source = tmp if directory else os.path.join(tmp, "live.hrlog")
        elif directory:
            Path(source).mkdir(parents=True, exist_ok=True)
        stream = LiveStream(source, options)
        print(
            f"hapticrig: live view on {stream.url} (Foxglove: Open connection -> Foxglove "
            f"WebSocket; layout rig/foxglove/hapticrig-live.json)",
            file=sys.stderr,
            flush=True,
        )
        stream.start()
        if options.wait_s > 0:
            if stream.wait_for_subscriber(options.wait_s):
                print("hapticrig: live view: a client subscribed; starting", file=sys.stderr)
            else:
                print(
                    f"hapticrig: live view: no client after {options.wait_s:g} s; starting",
                    file=sys.stderr,
                )
        try:
            yield source
        except BaseException as exc:
            stream.event(f"run refused or failed: {exc}", 4)
            raise
        finally:
            stream.close()
            print(
                f"hapticrig: live view: sent {stream.sent}, dropped {stream.dropped} "
                f"(stream thread CPU {stream.cpu_s:.3f} s)",
                file=sys.stderr,
            )


def with_live_view(func: Callable[[argparse.Namespace], int]) -> Callable[..., int]:
    """Wrap a command whose trials run through the loop (``validate``) with ``--live``.

    With ``--live`` every trial keeps its log in a temporary directory that the
    stream follows (every trial runs through the real-time loop, lockstep on
    ``sim://``); without it the command is unchanged.
    """

    @functools.wraps(func)
    def run(args: argparse.Namespace) -> int:
        if not getattr(args, "live", False):
            return func(args)
        from .experiments.trials import current_settings, trial_settings

        with live_view(args, None, directory=True) as folder:
            settings = current_settings()._replace(log_dir=str(folder))
            with trial_settings(settings):
                return func(args)

    return run
