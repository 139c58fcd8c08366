"""Run logs in MCAP: what system identification fits, in a container other tools read.

**Why MCAP.** It is the robotics log container (ROS 2's default bag format, read by Foxglove,
the ``mcap`` CLI and libraries in six languages); it is written as a stream, so a run that
dies keeps everything up to its last message (a Parquet file is unreadable until its footer
is written); and every channel carries its own schema, so a log explains itself.

**Schema** (``softarm-gym-log/1``; messages are JSON, each channel's schema is a JSON Schema
stored in the file; NaN, such as a marker the mocap lost, is written as ``null``):

========================  ======  ==========================================================
topic                     when    fields
========================  ======  ==========================================================
``/softarm/meta``         once    ``format``, ``package_version``, ``backend`` (class name),
                                  ``backend_detail`` (rig: port and jrk devices), ``env_id``,
                                  ``control_mode``, ``realism``, geometry (``n_segments``,
                                  ``segment_length`` m, ``base_angle`` rad, ``stroke`` m,
                                  ``control_period`` s); simulation only: ``params`` (the
                                  :class:`~softarm_gym.params.SystemParams`) and ``rig_instance``
                                  (the true non-idealities, or null)
``/softarm/reset``        reset   ``episode``, ``seed``, ``time`` (0), ``markers`` ((n+1) x 2, m,
                                  arm frame, as measured), ``piston_positions`` (2n, m);
                                  simulation: ``rig_instance`` of this episode
``/softarm/step``         step    ``episode``, ``step``, ``time`` (s since reset, end of the
                                  period), ``action`` (the policy's, in [-1, 1]), ``piston_targets``
                                  (m, in force during the period), ``voltages`` (V, voltage mode,
                                  else null), ``piston_positions``, ``markers``, ``reward``,
                                  ``terminated``, ``truncated``, ``info`` (its scalar entries)
========================  ======  ==========================================================

The log time of every message is the wall clock (ns) when it was written; ``time`` is the
backend's clock, which identification replays.

**A run that dies.** :class:`RunLogger` closes a chunk and flushes it to the operating system every
:data:`FLUSH_SECONDS` of the backend's clock, so a process that is killed loses at most that much.
:func:`read_log` reads such a log (no footer, a torn last chunk) up to its last whole chunk, with a
warning that says how much it read.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import gymnasium as gym
import numpy as np

from softarm_gym import __version__

__all__ = [
    "FLUSH_SECONDS",
    "FORMAT",
    "TOPICS",
    "LogError",
    "Episode",
    "RunLog",
    "LogWriter",
    "RunLogger",
    "read_log",
]

FORMAT = "softarm-gym-log/1"
TOPICS = ("/softarm/meta", "/softarm/reset", "/softarm/step")
FLUSH_SECONDS = 2.0
"""Backend time between two flushes of a :class:`RunLogger`'s file: what a killed run may lose (a
chunk a flush costs a few hundred bytes of compression)."""

_NUMBERS = {"type": "array", "items": {"type": ["number", "null"]}}
_MARKERS = {"type": "array", "items": _NUMBERS}
_SCHEMAS: dict[str, dict[str, Any]] = {
    "/softarm/meta": {
        "type": "object",
        "required": ["format", "backend", "n_segments", "segment_length", "base_angle", "stroke", "control_period"],
        "properties": {
            "format": {"const": FORMAT},
            "backend": {"type": "string"},
            "n_segments": {"type": "integer"},
            "segment_length": {"type": "number"},
            "base_angle": {"type": "number"},
            "stroke": {"type": "number"},
            "control_period": {"type": "number"},
            "params": {"type": ["object", "null"]},
            "rig_instance": {"type": ["object", "null"]},
        },
    },
    "/softarm/reset": {
        "type": "object",
        "required": ["episode", "time", "markers", "piston_positions"],
        "properties": {
            "episode": {"type": "integer"},
            "seed": {"type": ["integer", "null"]},
            "time": {"type": "number"},
            "markers": _MARKERS,
            "piston_positions": _NUMBERS,
        },
    },
    "/softarm/step": {
        "type": "object",
        "required": ["episode", "step", "time", "piston_targets", "piston_positions", "markers"],
        "properties": {
            "episode": {"type": "integer"},
            "step": {"type": "integer"},
            "time": {"type": "number"},
            "action": _NUMBERS,
            "piston_targets": _NUMBERS,
            "voltages": {"type": ["array", "null"]},
            "piston_positions": _NUMBERS,
            "markers": _MARKERS,
            "reward": {"type": "number"},
            "terminated": {"type": "boolean"},
            "truncated": {"type": "boolean"},
            "info": {"type": "object"},
        },
    },
}


class LogError(ValueError):
    """A log that cannot be used; the message names the file and what is wrong."""


def _plain(value: Any) -> Any:
    """JSON-ready: arrays to lists, NaN and inf to None, numpy scalars to Python ones."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    return value


def _scalars(info: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, value in info.items():
        if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating, str)):
            out[key] = _plain(value)
    return out


class LogWriter:
    """Writes the three channels of a log to ``path`` (MCAP, JSON messages); a context manager.
    :meth:`flush` ends the chunk in progress and hands it to the operating system."""

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library=f"softarm-gym {__version__}")
        self._channels = {}
        for topic in TOPICS:
            schema = self._writer.register_schema(topic, "jsonschema", json.dumps(_SCHEMAS[topic]).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", schema)
        self._sequence = 0
        self.closed = False

    def write(self, topic: str, message: dict[str, Any]) -> None:
        now = time.time_ns()
        self._sequence += 1
        data = json.dumps(_plain(message), allow_nan=False).encode()
        self._writer.add_message(
            self._channels[topic], log_time=now, data=data, publish_time=now, sequence=self._sequence
        )

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def backend_meta(env: gym.Env, env_id: str | None = None) -> dict[str, Any]:
    """The ``/softarm/meta`` message of a softarm env."""
    base: Any = env.unwrapped
    b = base.backend
    meta: dict[str, Any] = {
        "format": FORMAT,
        "package_version": __version__,
        "backend": type(b).__name__,
        "env_id": env_id or (env.spec.id if env.spec is not None else None),
        "control_mode": base.control_mode,
        "realism": base.realism,
        "n_segments": b.n_segments,
        "segment_length": b.segment_length,
        "base_angle": b.base_angle,
        "stroke": b.stroke,
        "control_period": b.control_period,
        "params": None,
        "rig_instance": None,
        "backend_detail": None,
    }
    meta.update(b.describe())  # the simulator's true parameters; the rig's port and devices
    return meta


class RunLogger(gym.Wrapper):
    """Log every reset and step of a softarm env to an MCAP file (schema: this module's docstring).

    Works on any backend: the simulator, the emulator and the rig (``make_rig_env(..., log=path)``).
    The file is complete after :meth:`close`; a run that dies keeps everything up to the last
    flush, at most :data:`FLUSH_SECONDS` of backend time before it.
    """

    def __init__(self, env: gym.Env, path: str | Path) -> None:
        super().__init__(env)
        self.log = LogWriter(path)
        meta = backend_meta(env)
        self.log.write("/softarm/meta", meta)
        self._flush_every = max(1, round(FLUSH_SECONDS / float(meta["control_period"])))
        self._episode = -1
        self._step = 0
        self._unflushed = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        self._episode += 1
        self._step = 0
        base: Any = self.env.unwrapped
        m = base.last_measurement
        self.log.write(
            "/softarm/reset",
            {
                "episode": self._episode,
                "seed": kwargs.get("seed"),
                "time": m.time,
                "markers": m.markers,
                "piston_positions": m.piston_positions,
                "rig_instance": base.backend.describe().get("rig_instance"),
            },
        )
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        base: Any = self.env.unwrapped
        m = base.last_measurement
        self._step += 1
        voltages = np.asarray(action, dtype=float) * 12.0 if base.control_mode == "voltage" else None
        self.log.write(
            "/softarm/step",
            {
                "episode": self._episode,
                "step": self._step,
                "time": m.time,
                "action": np.asarray(action),
                "piston_targets": m.piston_targets,
                "voltages": voltages,
                "piston_positions": m.piston_positions,
                "markers": m.markers,
                "reward": float(reward),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
                "info": _scalars(info),
            },
        )
        self._unflushed += 1
        if self._unflushed >= self._flush_every:
            self.log.flush()
            self._unflushed = 0
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self.log.close()
        super().close()


@dataclass
class Episode:
    """One episode of a log as arrays: frame 0 is the reset, frame t the end of step t."""

    times: np.ndarray
    """(T+1,) s"""
    markers: np.ndarray
    """(T+1, n+1, 2) m, NaN where the mocap lost a marker"""
    piston_positions: np.ndarray
    """(T+1, 2n) m"""
    piston_targets: np.ndarray
    """(T, 2n) m, in force during step t"""
    voltages: np.ndarray | None
    """(T, 2n) V in voltage mode, else None"""
    rig_instance: dict[str, Any] | None = None


@dataclass
class RunLog:
    """A whole log: its meta message and its episodes."""

    path: Path
    meta: dict[str, Any]
    episodes: list[Episode] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return float(sum(e.times[-1] - e.times[0] for e in self.episodes))


def _array(values: Any, shape: tuple[int, ...], what: str, path: Path) -> np.ndarray:
    try:
        array = np.array(
            [
                [np.nan if v is None else v for v in row] if isinstance(row, list) else (np.nan if row is None else row)
                for row in values
            ],
            dtype=float,
        )
    except (TypeError, ValueError) as err:
        raise LogError(f"{path}: {what} is not numeric ({err})") from None
    if array.shape != shape:
        raise LogError(f"{path}: {what} has shape {array.shape}, expected {shape}")
    return array


MAX_CHUNK_BYTES = 64 << 20
"""The largest uncompressed chunk a log may hold (the writer's chunks are about 1 MiB)."""
MAX_LOG_BYTES = 2 << 30
"""The largest uncompressed log (about 10 hours at 20 Hz)."""


def _check_chunks(path: Path) -> None:
    """Refuse a decompression bomb before anything is inflated: every chunk's stated size is
    bounded, and a zstd frame must state the same size (so it cannot inflate past it)."""
    import zstandard
    from mcap.exceptions import EndOfFile
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    total = 0
    with open(path, "rb") as f:
        records = StreamReader(f, emit_chunks=True, record_size_limit=MAX_CHUNK_BYTES).records
        while True:
            try:
                record = next(records)
            except (StopIteration, EndOfFile):  # the end, or a torn last record: read_log says which
                return
            if not isinstance(record, Chunk):
                continue
            total += record.uncompressed_size
            if record.uncompressed_size > MAX_CHUNK_BYTES or total > MAX_LOG_BYTES:
                raise LogError(
                    f"{path}: a chunk inflates to {record.uncompressed_size} bytes (limit {MAX_CHUNK_BYTES})"
                )
            if record.compression == "zstd":
                if zstandard.frame_content_size(record.data) != record.uncompressed_size:
                    raise LogError(f"{path}: a zstd chunk does not state its own size")
            elif record.compression != "":
                raise LogError(f"{path}: chunk compression {record.compression!r} (the logs use zstd)")


def _messages(path: Path) -> tuple[list[tuple[str, dict[str, Any]]], bool]:
    """Every message as ``(topic, body)`` in file order, and whether the file ends early (no footer:
    the writer was killed). A stream read, so a log without its summary still reads."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Footer, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    out: list[tuple[str, dict[str, Any]]] = []
    with open(path, "rb") as f:
        records = StreamReader(f, validate_crcs=True, record_size_limit=MAX_CHUNK_BYTES).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return out, True
            except EndOfFile:
                return out, True
            if isinstance(record, Footer):
                return out, False
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                body = json.loads(record.data)
                if not isinstance(body, dict):
                    raise LogError(f"{path}: a {topics.get(record.channel_id)} message is not a JSON object")
                out.append((topics[record.channel_id], body))


def read_log(path: str | Path) -> RunLog:
    """Read and check a log; every problem is a :class:`LogError` naming the file. A log whose writer
    died is read up to its last whole chunk, with a warning."""
    from mcap.exceptions import McapError

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    meta: dict[str, Any] | None = None
    raw: dict[int, dict[str, Any]] = {}
    order: list[int] = []
    try:
        _check_chunks(path)
        messages, torn = _messages(path)
        for topic, body in messages:
            if topic == "/softarm/meta":
                meta = body
            elif topic == "/softarm/reset":
                raw[body["episode"]] = {"reset": body, "steps": []}
                order.append(body["episode"])
            elif topic == "/softarm/step":
                if body["episode"] not in raw:
                    raise LogError(f"{path}: a step of episode {body['episode']} before its reset")
                raw[body["episode"]]["steps"].append(body)
    except LogError:
        raise
    except (McapError, KeyError, TypeError, EOFError, ValueError, OSError, RecursionError, OverflowError) as err:
        raise LogError(f"{path}: truncated or not a softarm-gym MCAP log ({type(err).__name__}: {err})") from None
    except Exception as err:  # the compression libraries' own errors (zstd) are not ValueErrors
        raise LogError(f"{path}: damaged MCAP log ({type(err).__name__}: {err})") from None
    if meta is None and torn:
        raise LogError(f"{path}: truncated or not a softarm-gym MCAP log (it ends before its first whole chunk)")
    if meta is None or meta.get("format") != FORMAT:
        raise LogError(f"{path}: no {FORMAT} meta message (not a softarm-gym log, or its start is missing)")
    n, period = int(meta["n_segments"]), float(meta["control_period"])
    log = RunLog(path, meta)
    for episode in order:
        reset, steps = raw[episode]["reset"], raw[episode]["steps"]
        if not steps:
            continue
        numbers = [s["step"] for s in steps]
        if numbers != list(range(1, len(steps) + 1)):
            raise LogError(f"{path}: episode {episode} has gaps in its steps (missing or reordered messages)")
        times = np.array([reset["time"]] + [s["time"] for s in steps], dtype=float)
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise LogError(f"{path}: episode {episode}: time is not increasing")
        if np.max(np.abs(np.diff(times) - period)) > 1e-6 * max(1.0, times[-1]):
            worst = float(np.max(np.diff(times)))
            raise LogError(
                f"{path}: episode {episode}: a gap in time ({worst:.3f} s between frames, the period is {period} s)"
            )
        T = len(steps)
        frames = [reset["markers"]] + [s["markers"] for s in steps]
        markers = np.array([_array(m, (n + 1, 2), "markers", path) for m in frames])
        pistons = _array(
            [reset["piston_positions"]] + [s["piston_positions"] for s in steps],
            (T + 1, 2 * n),
            "piston_positions",
            path,
        )
        targets = _array([s["piston_targets"] for s in steps], (T, 2 * n), "piston_targets", path)
        voltages = None
        if steps[0].get("voltages") is not None:
            voltages = _array([s["voltages"] for s in steps], (T, 2 * n), "voltages", path)
        log.episodes.append(Episode(times, markers, pistons, targets, voltages, reset.get("rig_instance")))
    if not log.episodes:
        raise LogError(f"{path}: no complete episode (a log needs a reset and at least one step)")
    if torn:
        steps = sum(len(e.piston_targets) for e in log.episodes)
        warnings.warn(
            f"{path} ends early (its writer did not finish: killed?); read its {steps} steps up to the last "
            "whole chunk",
            stacklevel=2,
        )
    return log
