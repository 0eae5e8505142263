"""Reading a session log (`session.record.session_log`) back, even one cut short by a crash.

    contents = read_session_log("session.mcap")
    contents.truncated                 # no footer: the writer did not finish
    contents.topic("/force")           # [LoggedMessage(log_time_ns, data), ...] in file order
    contents.recording()               # /estimation/input as an `estimation.recording.Recording`
    contents.pipeline_config()         # the session's estimation settings (None if not logged)

The file is read record by record from the start (mcap's `StreamReader`), never through the
summary at its end, so a file cut anywhere reads the same way: every message of every complete
chunk (each checked against its CRC), then `truncated` with what stopped the reading and the
byte where the good part ends (`damage_report()`). A file that does not begin with MCAP's magic
is refused with `SessionLogError`; so is a folder or an empty file (`check_log_file`, cheap,
for a command to call before anything else).
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import typing
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC

from ...estimation.pipeline import PipelineConfig
from ...estimation.recording import CAMERA, COMMAND, ENCODER, FORCE, Recording, RecordingError
from .session_log import (
    ESTIMATION_METADATA,
    ESTIMATION_STREAMS,
    FORMAT,
    INPUT_TOPIC,
    PIPELINE_CONFIG_KEY,
    SESSION_METADATA,
    STOP_TOPIC,
)

MAGIC = MCAP0_MAGIC  # the 8 bytes every MCAP file begins with
RECORD_HEADER_BYTES = 9  # opcode (1) and length (8, little-endian) before every record
# MCAP's opcodes: 0x01-0x0F are defined, 0x80-0xFF are private records a reader skips; the
# rest (0x00 above all: the zeros of a sparse or wiped file) cannot begin a record.
_VALID_OPCODES = frozenset(range(0x01, 0x10)) | frozenset(range(0x80, 0x100))
# What a cut or damaged record raises inside mcap's reader (a short read, a bad length, a chunk
# that does not decompress or fails its CRC, text that is not UTF-8).
_UNREADABLE = (McapError, EOFError, struct.error, ValueError, zstandard.ZstdError)


class SessionLogError(ValueError):
    """The file is missing, not an MCAP file, or not a session log that can be used."""


class LoggedMessage(NamedTuple):
    """One message: its log_time (ns, the rig's clock) and its JSON payload."""

    log_time_ns: int
    data: dict[str, Any]


@dataclass
class SessionLogContents:
    """What `read_session_log` found.

    metadata: each metadata record's name -> its key-values (strings); messages: topic ->
    its decoded messages in file order (JSON channels; topics not asked for are left out);
    schema_names: topic -> its schema's name; undecoded: topic -> the number of messages of
    channels that are not JSON (kept out of `messages`); chunks: the complete chunks read;
    truncated: the file has no complete footer (detail says where the reading stopped).
    """

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    messages: dict[str, list[LoggedMessage]] = field(default_factory=dict)
    schema_names: dict[str, str] = field(default_factory=dict)
    undecoded: dict[str, int] = field(default_factory=dict)
    chunks: int = 0
    truncated: bool = False
    detail: str = ""
    size_bytes: int = 0
    good_bytes: int = 0  # the file's first good_bytes hold whole records, all read

    @property
    def message_count(self) -> int:
        return sum(len(messages) for messages in self.messages.values())

    def damage_report(self) -> str:
        """One line for a log cut short or damaged: where (byte), why, and what was
        recovered; "" for a whole log."""
        if not self.truncated:
            return ""
        return (f"{self.path} is cut short or damaged at byte {self.good_bytes:,} of "
                f"{self.size_bytes:,} ({self.detail}); recovered {self.message_count} "
                f"messages on {len(self.messages)} topics from the {self.chunks} complete "
                "chunk(s) before it")

    def topic(self, name: str) -> list[LoggedMessage]:
        """The messages of one topic ([] when there are none)."""
        return self.messages.get(name, [])

    @property
    def is_session_log(self) -> bool:
        """Written by `session.record.session_log` (its metadata says so)."""
        return self.metadata.get(SESSION_METADATA, {}).get("format") == FORMAT

    def session_config(self) -> dict[str, Any]:
        """The session's settings as logged (JSON, SI units), {} when not in the file."""
        text = self.metadata.get(SESSION_METADATA, {}).get("session_config")
        if text is None:
            return {}
        try:
            settings = json.loads(text)
        except ValueError:
            raise SessionLogError(f"{self.path}: the logged session settings are not JSON"
                                  ) from None
        return settings if isinstance(settings, dict) else {}

    def stop(self) -> dict[str, Any] | None:
        """The /stop message (t_s, reason, detail), None when the log has none."""
        stops = self.topic(STOP_TOPIC)
        return stops[-1].data if stops else None

    def pipeline_config(self) -> PipelineConfig | None:
        """The estimation settings the session ran with (None when not in the file)."""
        text = self.metadata.get(ESTIMATION_METADATA, {}).get(PIPELINE_CONFIG_KEY)
        if text is None:
            return None
        try:
            return pipeline_config_from_json(text)
        except SessionLogError as error:
            raise SessionLogError(f"{self.path}: the logged estimation settings cannot be "
                                  f"used: {error}") from None

    def recording(self) -> Recording:
        """Every event the session fed to the estimation (/estimation/input) as a Recording;
        a camera frame without the marker comes back as not found."""
        streams: dict[str, tuple[list[float], list[float]]] = {
            stream: ([], []) for stream in ESTIMATION_STREAMS}
        for index, message in enumerate(self.topic(INPUT_TOPIC)):
            data = message.data
            try:
                times, values = streams[data["stream"]]
                value = data.get("value")
                if value is None:
                    value = float(data["value_text"]) if "value_text" in data else math.nan
                times.append(float(data["t_s"]))
                values.append(float(value))
            except (KeyError, TypeError, ValueError) as error:
                raise SessionLogError(f"{self.path}: {INPUT_TOPIC} message {index} is "
                                      f"malformed ({type(error).__name__}: {error}): "
                                      f"{data!r}") from None

        def arrays(stream: str) -> tuple[np.ndarray, np.ndarray]:
            times, values = streams[stream]
            return np.asarray(times, dtype=float), np.asarray(values, dtype=float)

        camera_t, camera_p = arrays(CAMERA)
        try:
            return Recording.from_streams(force=arrays(FORCE), encoder=arrays(ENCODER),
                                          camera=(camera_t, camera_p, np.isfinite(camera_p)),
                                          commands=arrays(COMMAND))
        except RecordingError as error:
            raise SessionLogError(f"{self.path}: {INPUT_TOPIC} is not a valid recording: "
                                  f"{error}") from None


def read_session_log(path: str | Path, topics: Iterable[str] | None = None) -> SessionLogContents:
    """Read an MCAP file written by `SessionLog`, complete or cut short (module docstring).

    topics: decode only these (None: all); the others are skipped, which is quicker.
    """
    path = check_log_file(path)
    wanted = None if topics is None else set(topics)
    contents = SessionLogContents(path)
    try:
        stream = path.open("rb")
    except OSError as error:
        raise SessionLogError(f"cannot open {path}: {error.strerror}") from None
    with stream:
        contents.size_bytes = path.stat().st_size
        head = stream.read(len(MAGIC))
        if head != MAGIC:
            if MAGIC.startswith(head):
                contents.truncated = True
                contents.detail = "the file ends inside MCAP's magic"
                return contents
            raise SessionLogError(f"{path} is not an MCAP file (it does not begin with MCAP's "
                                  "magic bytes)")
        framed_bytes, framing_problem = _framed_bytes(stream, contents.size_bytes)
        stream.seek(0)
        bounded = _BoundedReader(stream, framed_bytes)
        _read_records(StreamReader(bounded, emit_chunks=True, validate_crcs=True), bounded,
                      contents, wanted)
        if framing_problem and contents.truncated:
            contents.detail = framing_problem
    return contents


def check_log_file(path: str | Path) -> Path:
    """The path, if it can be a log: SessionLogError (what to give instead) for a missing
    path, a folder or an empty file. Cheap: a command checks its input first."""
    path = Path(path)
    if path.is_dir():
        raise SessionLogError(f"{path} is a folder; give the session.mcap inside it")
    if not path.is_file():
        raise SessionLogError(f"no session log at {path}: the file does not exist; check the "
                              "path")
    if path.stat().st_size == 0:
        raise SessionLogError(f"{path} is empty (0 bytes): a session killed before it logged "
                              "anything, or a failed copy; give the session.mcap a session "
                              "wrote")
    return path


def require_usable(contents: SessionLogContents, topic: str | None = None, *,
                   stream: str = "", purpose: str) -> None:
    """What every reader of a log (export, replay) calls usable: a session log (its metadata
    says so) holding messages, on `topic` (the `stream` a reader needs) when given;
    SessionLogError saying which it is not, `purpose` the consequence ("nothing to replay"),
    and the damage, if any."""
    damage = f" ({contents.damage_report()})" if contents.truncated else ""
    if not contents.is_session_log:
        raise SessionLogError(f"{contents.path} is not a session log (it lacks a session's "
                              f"metadata): {purpose}{damage}")
    if topic is not None and not contents.topic(topic):
        raise SessionLogError(f"{contents.path} is a session log with no {stream or 'messages'} "
                              f"({topic} is empty or missing): {purpose}{damage}")
    if contents.message_count == 0:
        raise SessionLogError(f"{contents.path} is a session log with no messages: "
                              f"{purpose}{damage}")


def _framed_bytes(stream: typing.BinaryIO, size: int) -> tuple[int, str]:
    """How many bytes from the start hold records whose opcodes are MCAP's, and why the rest
    does not ("" if it all does). mcap's reader skips a record of an unknown opcode without a
    word, 9 bytes at a time, so a file of zeros after its magic would keep it busy for
    minutes; the framing is walked here first, by seeking from header to header."""
    position = len(MAGIC)
    while position + RECORD_HEADER_BYTES <= size:
        stream.seek(position)
        header = stream.read(RECORD_HEADER_BYTES)
        opcode = header[0]
        if opcode not in _VALID_OPCODES:
            return position, f"no MCAP record begins there (opcode 0x{opcode:02x})"
        position += RECORD_HEADER_BYTES + int.from_bytes(header[1:], "little")
    return size, ""


class _BoundedReader:
    """The first `limit` bytes of a binary file, and how far the reading has got (bytes)."""

    def __init__(self, stream: typing.BinaryIO, limit: int) -> None:
        self.stream, self.limit, self.position = stream, limit, 0

    def read(self, size: int = -1) -> bytes:
        remaining = self.limit - self.position
        data = self.stream.read(remaining if size < 0 else min(size, remaining))
        self.position += len(data)
        return data


def _read_records(reader: StreamReader, bounded: _BoundedReader, contents: SessionLogContents,
                  wanted: set[str] | None) -> None:
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    records = reader.records
    footer = False
    contents.good_bytes = len(MAGIC)
    while True:
        try:
            record = next(records)
            inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [
                record]
        except StopIteration:
            break
        except _UNREADABLE as error:
            contents.truncated = True
            contents.detail = ("in the closing magic, after the footer" if footer else
                               f"{type(error).__name__}: {str(error) or 'end of file'}")
            return
        contents.good_bytes = bounded.position
        if isinstance(record, Chunk):
            contents.chunks += 1
        for item in inner:
            if isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel):
                channels[item.id] = item
                schema = schemas.get(item.schema_id)
                if schema is not None:
                    contents.schema_names[item.topic] = schema.name
            elif isinstance(item, Message):
                _add_message(item, channels, contents, wanted)
            elif isinstance(item, Metadata):
                contents.metadata[item.name] = dict(item.metadata)
            elif isinstance(item, Footer):
                footer = True
    if not footer:  # the reader stops only at a footer; be explicit all the same
        contents.truncated = True
        contents.detail = "the file has no footer"
    contents.good_bytes = bounded.position


def _add_message(message: Message, channels: dict[int, Channel], contents: SessionLogContents,
                 wanted: set[str] | None) -> None:
    channel = channels.get(message.channel_id)
    if channel is None:
        raise SessionLogError(f"{contents.path}: a message on channel {message.channel_id}, "
                              "which was never declared (not a valid MCAP file)")
    topic = channel.topic
    if wanted is not None and topic not in wanted:
        return
    if channel.message_encoding != "json":
        contents.undecoded[topic] = contents.undecoded.get(topic, 0) + 1
        return
    try:
        data = json.loads(message.data)
    except ValueError as error:
        raise SessionLogError(f"{contents.path}: a message on {topic} is not JSON "
                              f"({error})") from None
    contents.messages.setdefault(topic, []).append(LoggedMessage(message.log_time, data))


# ------------------------------------------------------------------------------ settings
def pipeline_config_from_json(text: str) -> PipelineConfig:
    """The inverse of `log.pipeline_config_to_json`; keys it does not know are refused."""
    try:
        data = json.loads(text)
    except ValueError as error:
        raise SessionLogError(f"not JSON ({error})") from None
    return _dataclass_from_dict(PipelineConfig, data, "PipelineConfig")


def _dataclass_from_dict(kind: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise SessionLogError(f"{where} must be an object, got {data!r}")
    hints = typing.get_type_hints(kind)
    names = [item.name for item in dataclasses.fields(kind)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise SessionLogError(f"{where} has unknown field(s) {', '.join(unknown)} (a log from "
                              "another stiffgrip version?)")
    values = {}
    for name in names:
        if name not in data:
            continue  # a field this log predates: its default
        value, hint = data[name], hints[name]
        if dataclasses.is_dataclass(hint):
            value = _dataclass_from_dict(hint, value, f"{where}.{name}")
        elif isinstance(value, list):
            value = tuple(value)
        values[name] = value
    try:
        return kind(**values)
    except (TypeError, ValueError) as error:
        raise SessionLogError(f"{where}: {error}") from None
