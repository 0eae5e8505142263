"""The session log: every raw stream of a grasp session in one MCAP file (`SessionLog`).

    log = open_session_log("session.mcap", {"rig": "sim", "seed": 0},
                           pipeline_config=config.pipeline)
    with log:
        GraspSession(rig, config, observers=[log]).run()

Messages are JSON (one jsonschema per channel, so Foxglove and other MCAP viewers show every
field); log_time and publish_time are the rig's clock in ns (clamped at 0), and each payload
also carries the exact time `t_s` (s) as a float, which is what replay uses. Topics (SI units):

    /force                     t_s, force_n, t_mcu_us, raw_counts (one message per sample)
    /gripper                   t_s, x_m, theta_rad, goal_rad, speed_rad_s, load, torque_nm,
                               voltage_v, temperature_c, torque_enabled, moving, error_bits
    /arm                       t_s, joint_rad (JOINT_NAMES order), joint_names
    /camera/<name>/detection   t_s, found, u_px, v_px
    /camera/<name>/image       foxglove.CompressedImage (JPEG, base64), only with images=True
    /command                   t_s, device, values (gripper: target_m, u_m; arm: per joint)
    /phase                     t_s, phase
    /target                    t_s, position_m, detail
    /estimate                  the EKF (x_m, variance_m2) and, in contact, compression_m,
                               force_n, fitted, the RLS fit (coefficients_cm_n, r2), the
                               change detector's CUSUM sums and alarm
    /verdict                   t_s, verdict (ok, nok), certain, compression_m, samples,
                               checks, reasons: the on-line inspection (`session --reference`)
    /stop                      t_s, reason, detail
    /estimation/input          stream, t_s, value: every event fed to the estimation, exactly

Metadata records: `stiffgrip.session` (format, version, the caller's metadata) and
`stiffgrip.estimation` (the pipeline's settings as JSON, so a replay defaults to them).

Crash safety: the file is chunked, and at least every `flush_interval_s` of wall time the
chunk in progress is closed and the file flushed (mcap's public `Writer.flush()`), both when a
message is written and, should the session go quiet, from a small background thread. A killed
process so leaves a file whose complete chunks hold everything up to its last flush;
`log_reader.read_session_log` reads such a file. The flush hands the bytes to the operating
system, which keeps them through a SIGKILL; `fsync=True` also waits for the disk (power loss).
"""

from __future__ import annotations

import base64
import dataclasses
import datetime
import json
import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer

from ... import __version__
from ...devices.dynamixel.gripper import GripperState
from ...estimation.pipeline import PipelineConfig, PipelineUpdate, StiffnessPipeline
from ...estimation.recording import STREAM_TIE_ORDER
from ...estimation.rls import EstimateNotReadyError
from ...kinematics import JOINT_NAMES
from ...link.records import ForceSample
from ..observer import SessionObserver

LOG_NAME = "session.mcap"  # its name in a run folder
FORMAT = "stiffgrip.session_log"
FORMAT_VERSION = 1
SESSION_METADATA = "stiffgrip.session"
ESTIMATION_METADATA = "stiffgrip.estimation"
PIPELINE_CONFIG_KEY = "pipeline_config"

FORCE_TOPIC = "/force"
GRIPPER_TOPIC = "/gripper"
ARM_TOPIC = "/arm"
COMMAND_TOPIC = "/command"
PHASE_TOPIC = "/phase"
TARGET_TOPIC = "/target"
ESTIMATE_TOPIC = "/estimate"
STOP_TOPIC = "/stop"
VERDICT_TOPIC = "/verdict"
HOLDING_TOPIC = "/holding"
# Declared at their first message only: a session without a reference has no verdict, one
# without --hold-compression no force hold, and every topic a log declares carries messages.
ON_DEMAND_TOPICS = (VERDICT_TOPIC, HOLDING_TOPIC)
INPUT_TOPIC = "/estimation/input"
ESTIMATION_STREAMS = STREAM_TIE_ORDER  # command, encoder, camera, force

# Small chunks: a crash loses at most the chunk in progress, and a viewer can seek finely.
DEFAULT_CHUNK_BYTES = 64 * 1024
DEFAULT_FLUSH_INTERVAL_S = 0.5  # half the one second, so a busy machine has slack
DEFAULT_JPEG_QUALITY = 80


def detection_topic(camera: str) -> str:
    return f"/camera/{camera}/detection"


def image_topic(camera: str) -> str:
    return f"/camera/{camera}/image"


# ------------------------------------------------------------------------------ schemas
def _object(title: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": properties}


_NUMBER = {"type": ["number", "null"]}
_INTEGER = {"type": ["integer", "null"]}
_BOOLEAN = {"type": "boolean"}
_STRING = {"type": "string"}
_T_S = {"type": "number", "description": "the rig's clock, s"}

SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    FORCE_TOPIC: ("stiffgrip.Force", _object("A force sample", {
        "t_s": _T_S, "force_n": _NUMBER, "t_mcu_us": _INTEGER, "raw_counts": _INTEGER})),
    GRIPPER_TOPIC: ("stiffgrip.Gripper", _object("The gripper servo read", {
        "t_s": _T_S, "x_m": _NUMBER, "theta_rad": _NUMBER, "goal_rad": _NUMBER,
        "speed_rad_s": _NUMBER, "load": _NUMBER, "torque_nm": _NUMBER, "voltage_v": _NUMBER,
        "temperature_c": _NUMBER, "torque_enabled": _BOOLEAN, "moving": _BOOLEAN,
        "error_bits": _INTEGER})),
    ARM_TOPIC: ("stiffgrip.Arm", _object("The arm's joint angles", {
        "t_s": _T_S, "joint_rad": {"type": "array", "items": _NUMBER},
        "joint_names": {"type": "array", "items": _STRING}})),
    COMMAND_TOPIC: ("stiffgrip.Command", _object("A command sent", {
        "t_s": _T_S, "device": _STRING,
        "values": {"type": "object", "additionalProperties": _NUMBER}})),
    PHASE_TOPIC: ("stiffgrip.Phase", _object("A phase begins", {"t_s": _T_S, "phase": _STRING})),
    TARGET_TOPIC: ("stiffgrip.Target", _object("The target located (base frame)", {
        "t_s": _T_S, "position_m": {"type": "array", "items": _NUMBER},
        "detail": {"type": "object"}})),
    ESTIMATE_TOPIC: ("stiffgrip.Estimate", _object("A completed position update", {
        "t_s": _T_S, "x_m": _NUMBER, "variance_m2": _NUMBER, "compression_m": _NUMBER,
        "force_n": _NUMBER, "force_samples": _INTEGER, "fitted": _BOOLEAN,
        "coefficients_cm_n": {"type": ["array", "null"], "items": _NUMBER}, "r2": _NUMBER,
        "cusum_lower": _NUMBER, "cusum_upper": _NUMBER,
        "alarm": {"type": ["integer", "null"], "description": "the alarm's direction"}})),
    VERDICT_TOPIC: ("stiffgrip.Verdict", _object("The part's on-line inspection verdict", {
        "t_s": _T_S, "verdict": _STRING, "certain": _BOOLEAN, "compression_m": _NUMBER,
        "samples": _INTEGER, "checks": {"type": "object"},
        "reasons": {"type": "array", "items": _STRING}})),
    HOLDING_TOPIC: ("stiffgrip.Holding", _object("A tick of the force hold", {
        "t_s": _T_S, "target_force_n": _NUMBER, "force_n": _NUMBER, "compression_m": _NUMBER,
        "target_m": _NUMBER})),
    STOP_TOPIC: ("stiffgrip.Stop", _object("The grasp ended", {
        "t_s": _T_S, "reason": _STRING, "detail": _STRING})),
    INPUT_TOPIC: ("stiffgrip.EstimationInput", _object("An event fed to the estimation", {
        "stream": {"type": "string", "enum": list(ESTIMATION_STREAMS)}, "t_s": _T_S,
        "value": {"type": ["number", "null"],
                  "description": "u_m, theta_rad, p_px or force_n; null: not found or not "
                                 "finite (value_text then says which)"},
        "value_text": _STRING})),
}
DETECTION_SCHEMA = ("stiffgrip.Detection", _object("The marker in a camera frame", {
    "t_s": _T_S, "found": _BOOLEAN, "u_px": _NUMBER, "v_px": _NUMBER}))
IMAGE_SCHEMA = ("foxglove.CompressedImage", _object("A compressed image", {
    "timestamp": _object("Timestamp", {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}),
    "frame_id": _STRING,
    "data": {"type": "string", "contentEncoding": "base64"},
    "format": _STRING}))


# ------------------------------------------------------------------------------ encoding
def _number(value: float | None) -> float | None:
    """A JSON number, or None for a missing or non-finite value (JSON has no NaN)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def json_ready(value: Any) -> Any:
    """value as plain JSON: dataclasses and dicts to objects, arrays and tuples to lists,
    non-finite floats to None, anything else unknown to its str."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {item.name: json_ready(getattr(value, item.name))
                for item in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(key): json_ready(item) for key, item in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [json_ready(item) for item in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _number(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


def pipeline_config_to_json(config: PipelineConfig) -> str:
    """The pipeline's settings as JSON; floats keep every bit (Python writes them by repr)."""
    return json.dumps(json_ready(config), sort_keys=True)


def log_time_ns(t_s: float) -> int:
    """MCAP's log_time: the rig's clock in ns (an unsigned field, so clamped at 0)."""
    return max(0, round(t_s * 1e9)) if math.isfinite(t_s) else 0


# ------------------------------------------------------------------------------ the writer
class SessionLog(SessionObserver):
    """A `SessionObserver` that writes every hook's data to an MCAP file (see the module doc).

    stream: the open binary file (closed by `close`); images: also write each camera frame as
    JPEG; flush_interval_s: close the chunk and flush at least this often (wall time, s);
    fsync: also wait for the disk at each flush; clock: the wall clock (s) the flushes keep to.
    """

    def __init__(self, stream: BinaryIO, *, chunk_size_bytes: int = DEFAULT_CHUNK_BYTES,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S, images: bool = False,
                 jpeg_quality: int = DEFAULT_JPEG_QUALITY, fsync: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(flush_interval_s) and flush_interval_s > 0):
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s}")
        self.images = images
        self.jpeg_quality = jpeg_quality
        self.flush_interval_s = flush_interval_s
        self.fsync = fsync
        self.message_counts: dict[str, int] = {}
        self.flushes = 0
        self.flush_failures = 0
        self._stream = stream
        self._clock = clock
        self._lock = threading.Lock()
        self._writer = Writer(stream, chunk_size=chunk_size_bytes,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"stiffgrip/{__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._estimation_written = False
        self._unflushed = False
        self._last_flush_s = clock()
        self._closed = threading.Event()
        for topic in SCHEMAS:
            if topic not in ON_DEMAND_TOPICS:
                self._channel(topic)
        self._flusher = threading.Thread(target=self._flush_while_open, daemon=True,
                                         name="session-log-flush")
        self._flusher.start()

    # ------------------------------------------------------------------ plumbing
    def _channel(self, topic: str) -> int:
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        if topic in SCHEMAS:
            name, schema = SCHEMAS[topic]
        elif topic.endswith("/image"):
            name, schema = IMAGE_SCHEMA
        else:
            name, schema = DETECTION_SCHEMA
        schema_id = self._schemas.get(name)
        if schema_id is None:
            schema_id = self._writer.register_schema(name, "jsonschema",
                                                     json.dumps(schema).encode())
            self._schemas[name] = schema_id
        channel = self._writer.register_channel(topic, "json", schema_id)
        self._channels[topic] = channel
        return channel

    def _write(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
        time_ns = log_time_ns(t_s)
        with self._lock:
            if self._closed.is_set():
                return
            count = self.message_counts.get(topic, 0)
            self._writer.add_message(self._channel(topic), time_ns, data, time_ns,
                                     sequence=count)
            self.message_counts[topic] = count + 1
            self._unflushed = True
            if self._clock() - self._last_flush_s >= self.flush_interval_s:
                self._flush_locked()

    def _flush_locked(self) -> None:
        # Writer.flush() ends the chunk in progress (an empty one is not written), writes it
        # with its message index and flushes the stream: everything so far is then readable.
        self._writer.flush()
        if self.fsync:
            os.fsync(self._stream.fileno())
        self._unflushed = False
        self._last_flush_s = self._clock()
        self.flushes += 1

    def flush(self) -> None:
        """Close the chunk in progress and flush the file now."""
        with self._lock:
            if not self._closed.is_set():
                self._flush_locked()

    def _flush_while_open(self) -> None:
        """The background flush, for when the session goes quiet between messages."""
        while not self._closed.wait(self.flush_interval_s / 4):
            with self._lock:
                due = self._clock() - self._last_flush_s >= self.flush_interval_s
                if self._unflushed and due and not self._closed.is_set():
                    try:
                        self._flush_locked()
                    except OSError:  # a full or vanished disk: counted; the next write tries
                        self.flush_failures += 1

    def add_metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record (strings stay, anything else is written as JSON); flushed."""
        record = {str(key): value if isinstance(value, str) else json.dumps(json_ready(value))
                  for key, value in values.items()}
        with self._lock:
            if self._closed.is_set():
                return
            self._writer.add_metadata(name, record)
            self._flush_locked()

    def write_pipeline_config(self, config: PipelineConfig) -> None:
        """Store the estimation's settings (once): replay defaults to them."""
        if self._estimation_written:
            return
        self._estimation_written = True
        self.add_metadata(ESTIMATION_METADATA, {PIPELINE_CONFIG_KEY:
                                                pipeline_config_to_json(config)})

    def close(self) -> None:
        """Finish the file (its summary and footer) and close it; safe to call twice."""
        with self._lock:
            if self._closed.is_set():
                return
            self._closed.set()
            try:
                self._writer.finish()
            finally:
                self._stream.close()
        # Outside the lock: the flusher may be waiting for it, and then sees the log closed.
        self._flusher.join()

    def __enter__(self) -> SessionLog:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ the hooks
    def phase(self, t_s: float, phase: str) -> None:
        self._write(PHASE_TOPIC, t_s, {"t_s": t_s, "phase": phase})

    def force(self, readings: list[ForceSample]) -> None:
        for reading in readings:
            self._write(FORCE_TOPIC, reading.t_host_s, {
                "t_s": reading.t_host_s, "force_n": _number(reading.force_n),
                "t_mcu_us": reading.t_mcu_us, "raw_counts": reading.raw_counts})

    def gripper(self, t_s: float, state: GripperState) -> None:
        servo = state.servo
        self._write(GRIPPER_TOPIC, t_s, {
            "t_s": t_s, "x_m": _number(state.x_m), "theta_rad": _number(state.theta_rad),
            "goal_rad": _number(servo.goal_rad), "speed_rad_s": _number(servo.speed_rad_s),
            "load": _number(servo.load), "torque_nm": _number(servo.torque_nm),
            "voltage_v": _number(servo.voltage_v), "temperature_c": _number(servo.temperature_c),
            "torque_enabled": bool(servo.torque_enabled), "moving": bool(servo.moving),
            "error_bits": int(servo.error_bits)})

    def arm(self, t_s: float, joint_rad: np.ndarray) -> None:
        self._write(ARM_TOPIC, t_s, {"t_s": t_s, "joint_rad": json_ready(joint_rad),
                                     "joint_names": list(JOINT_NAMES)})

    def detection(self, t_s: float, camera: str, uv_px: tuple[float, float] | None,
                  frame: np.ndarray | None) -> None:
        u_px, v_px = (None, None) if uv_px is None else (_number(uv_px[0]), _number(uv_px[1]))
        self._write(detection_topic(camera), t_s, {"t_s": t_s, "found": uv_px is not None,
                                                   "u_px": u_px, "v_px": v_px})
        if self.images and frame is not None:
            self._write(image_topic(camera), t_s, self._jpeg(t_s, camera, frame))

    def _jpeg(self, t_s: float, camera: str, frame: np.ndarray) -> dict[str, Any]:
        import cv2  # only when images are logged: OpenCV takes a while to import

        ok, encoded = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise ValueError(f"OpenCV could not encode a {frame.shape} frame as JPEG")
        time_ns = log_time_ns(t_s)
        return {"timestamp": {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000},
                "frame_id": camera, "format": "jpeg",
                "data": base64.b64encode(encoded.tobytes()).decode("ascii")}

    def command(self, t_s: float, device: str, values: dict[str, float]) -> None:
        self._write(COMMAND_TOPIC, t_s, {"t_s": t_s, "device": device,
                                         "values": json_ready(values)})

    def fed(self, stream: str, t_s: float, value: float | None) -> None:
        payload: dict[str, Any] = {"stream": stream, "t_s": t_s, "value": _number(value)}
        if value is not None and payload["value"] is None:
            # NaN or an infinity, fed as such: kept as text so replay feeds the same.
            payload["value_text"] = repr(float(value))
        self._write(INPUT_TOPIC, t_s, payload)

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        self.write_pipeline_config(pipeline.config)
        coefficients, r2 = None, None
        if update.fitted and pipeline.fit_ready:
            coefficients = [_number(c) for c in pipeline.curve().coefficients_cm_n]
            try:
                r2 = _number(pipeline.r_squared)
            except EstimateNotReadyError:
                r2 = None
        detector = pipeline.detector
        monitoring = detector.monitoring
        self._write(ESTIMATE_TOPIC, update.t_s, {
            "t_s": update.t_s, "x_m": _number(update.estimate.x_m),
            "variance_m2": _number(update.estimate.variance_m2),
            "compression_m": _number(update.compression_m), "force_n": _number(update.force_n),
            "force_samples": update.force_samples, "fitted": update.fitted,
            "coefficients_cm_n": coefficients, "r2": r2,
            "cusum_lower": _number(detector.cusum.g_lower) if monitoring else None,
            "cusum_upper": _number(detector.cusum.g_upper) if monitoring else None,
            "alarm": None if update.alarm is None else int(update.alarm.direction)})

    def target(self, t_s: float, position_m: np.ndarray, detail: dict[str, Any]) -> None:
        self._write(TARGET_TOPIC, t_s, {"t_s": t_s, "position_m": json_ready(position_m),
                                        "detail": json_ready(detail)})

    def holding(self, t_s: float, values: dict[str, float]) -> None:
        self._write(HOLDING_TOPIC, t_s, {"t_s": t_s, **values})

    def verdict(self, t_s: float, verdict: dict[str, Any]) -> None:
        self._write(VERDICT_TOPIC, t_s, {**json_ready(verdict), "t_s": t_s})

    def stop(self, t_s: float, reason: str, detail: str) -> None:
        self._write(STOP_TOPIC, t_s, {"t_s": t_s, "reason": reason, "detail": detail})


def open_session_log(path: str | Path, metadata: dict[str, Any] | None = None, *,
                     pipeline_config: PipelineConfig | None = None,
                     session_config: Any = None, **options: Any) -> SessionLog:
    """Create the MCAP file at path (its folder too) and return its `SessionLog`.

    metadata: the caller's key-values for `stiffgrip.session` (seed, rig, ...);
    pipeline_config: the estimation's settings (else taken from the first estimate);
    session_config: the whole session's settings (a dataclass), stored for reference;
    options: `SessionLog`'s (images, flush_interval_s, chunk_size_bytes, fsync, ...).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stream = path.open("wb")
    try:
        log = SessionLog(stream, **options)
    except Exception:
        stream.close()
        raise
    session: dict[str, Any] = dict(metadata or {})
    if session_config is not None:
        session["session_config"] = json.dumps(json_ready(session_config), sort_keys=True)
    # The format keys last: the caller's metadata cannot make the file look foreign.
    session.update({"format": FORMAT, "format_version": str(FORMAT_VERSION),
                    "stiffgrip_version": __version__,
                    "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat()})
    log.add_metadata(SESSION_METADATA, session)
    if pipeline_config is None and session_config is not None:
        pipeline_config = getattr(session_config, "pipeline", None)
    if pipeline_config is not None:
        log.write_pipeline_config(pipeline_config)
    return log
