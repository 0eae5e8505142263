"""Load and validate the protocol spec (protocol/messages.toml), the wire format's single source.

The spec is read once per `load_spec()` call and returned as an immutable `ProtocolSpec`; the codec,
the firmware twin and the C++ header generator all work from that object.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..toml_files import tomllib

FIELD_FORMATS: dict[str, str] = {"u8": "B", "u16": "H", "u32": "I", "i32": "i", "f32": "f"}
BYTES_TYPE = "bytes"
FRAME_OVERHEAD = 4  # msg_id, seq, crc16


class SpecError(ValueError):
    """The protocol spec file is malformed; the message names the file and the offending entry."""


@dataclass(frozen=True)
class Field:
    name: str
    type: str
    doc: str = ""

    @property
    def size(self) -> int:
        """Encoded size in bytes (0 for the variable-length `bytes` field)."""
        return 0 if self.type == BYTES_TYPE else struct.calcsize("<" + FIELD_FORMATS[self.type])


@dataclass(frozen=True)
class Message:
    name: str
    id: int
    direction: str
    doc: str
    fields: tuple[Field, ...]

    @property
    def fixed_fields(self) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.type != BYTES_TYPE)

    @property
    def has_bytes_tail(self) -> bool:
        return bool(self.fields) and self.fields[-1].type == BYTES_TYPE

    @property
    def struct_format(self) -> str:
        return "<" + "".join(FIELD_FORMATS[f.type] for f in self.fixed_fields)

    @property
    def fixed_size(self) -> int:
        return struct.calcsize(self.struct_format)


@dataclass(frozen=True)
class Record:
    """An EEPROM record: version byte, packed fields, crc16."""

    name: str
    version: int
    eeprom_address: int
    fields: tuple[Field, ...]

    @property
    def struct_format(self) -> str:
        return "<" + "".join(FIELD_FORMATS[f.type] for f in self.fields)

    @property
    def size(self) -> int:
        """Bytes in EEPROM, version and CRC included."""
        return 1 + struct.calcsize(self.struct_format) + 2


@dataclass(frozen=True)
class ResultCode:
    name: str
    code: int
    text: str


@dataclass(frozen=True)
class ProtocolSpec:
    version: int
    max_payload: int
    default_rate_hz: int
    min_rate_hz: int
    status_period_ms: int
    default_baud: int
    tare_default_samples: int
    max_rate_by_baud: dict[int, int]
    boards: dict[str, int]
    calibration_models: dict[str, int]
    results: tuple[ResultCode, ...]
    messages: tuple[Message, ...]
    records: tuple[Record, ...]
    schema_hash: int
    firmware_version: tuple[int, int, int]
    sampler: SamplerTiming
    tx_ring_bytes: int  # the firmware's UART transmit ring (one slot stays empty)
    control_queue_length: int  # control frames (ACK, NACK, HELLO, ...) waiting for that ring

    @property
    def max_body(self) -> int:
        return self.max_payload + FRAME_OVERHEAD

    def message(self, name: str) -> Message:
        for message in self.messages:
            if message.name == name:
                return message
        raise KeyError(f"no message named {name!r} in the protocol spec")

    def message_by_id(self, message_id: int) -> Message | None:
        for message in self.messages:
            if message.id == message_id:
                return message
        return None

    def record(self, name: str) -> Record:
        for record in self.records:
            if record.name == name:
                return record
        raise KeyError(f"no record named {name!r} in the protocol spec")

    def result(self, code_or_name: int | str) -> ResultCode:
        for result in self.results:
            if code_or_name in (result.code, result.name):
                return result
        raise KeyError(f"no result code {code_or_name!r} in the protocol spec")

    def max_rate_hz(self, baud: int) -> int:
        try:
            return self.max_rate_by_baud[baud]
        except KeyError:
            known = ", ".join(str(b) for b in sorted(self.max_rate_by_baud))
            raise SpecError(f"baud {baud} has no entry in the spec; known: {known}") from None


@dataclass(frozen=True)
class SamplerTiming:
    """The board's MCU clock and Timer1, as [sampler] in the spec gives them."""

    f_cpu_hz: int
    timer1_prescalers: tuple[int, ...]
    timer1_max_count: int

    @property
    def cycles_per_us(self) -> int:
        return self.f_cpu_hz // 1_000_000


def default_spec_path() -> Path:
    """The spec shipped inside the wheel, else the repository's protocol/messages.toml."""
    packaged = resources.files("stiffgrip.protocol").joinpath("messages.toml")
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[3] / "protocol" / "messages.toml"


def _require(table: dict, key: str, where: str):
    if key not in table:
        raise SpecError(f"{where}: missing key {key!r}")
    return table[key]


def _parse_fields(entries: list, where: str) -> tuple[Field, ...]:
    fields = []
    for index, entry in enumerate(entries):
        field_where = f"{where} field {index}"
        name = _require(entry, "name", field_where)
        kind = _require(entry, "type", field_where)
        if kind not in FIELD_FORMATS and kind != BYTES_TYPE:
            raise SpecError(f"{field_where} ({name}): unknown type {kind!r}")
        if kind == BYTES_TYPE and index != len(entries) - 1:
            raise SpecError(f"{field_where} ({name}): a bytes field must be the last field")
        fields.append(Field(name=name, type=kind, doc=entry.get("doc", "")))
    names = [f.name for f in fields]
    if len(set(names)) != len(names):
        raise SpecError(f"{where}: duplicate field names")
    return tuple(fields)


def canonical_text(data: dict) -> str:
    """The text the schema hash is taken over: every definition that changes the wire format."""
    lines = [f"protocol {data['protocol']['version']} {data['protocol']['max_payload']}"]
    for message in sorted(data["messages"], key=lambda m: m["id"]):
        fields = " ".join(f"{f['type']}:{f['name']}" for f in message.get("fields", []))
        lines.append(f"message {message['id']} {message['name']} {fields}")
    for record in data.get("records", []):
        fields = " ".join(f"{f['type']}:{f['name']}" for f in record["fields"])
        lines.append(f"record {record['name']} {record['version']} {fields}")
    for result in sorted(data.get("results", []), key=lambda r: r["code"]):
        lines.append(f"result {result['code']} {result['name']}")
    for model in data.get("calibration_models", []):
        lines.append(f"model {model['id']} {model['name']}")
    return "\n".join(lines) + "\n"


def parse_spec(data: dict, origin: str = "<spec>") -> ProtocolSpec:
    protocol = _require(data, "protocol", origin)
    buffers = _require(data, "buffers", origin)
    messages = []
    for entry in _require(data, "messages", origin):
        where = f"{origin}: message {entry.get('name', '?')}"
        direction = _require(entry, "direction", where)
        if direction not in ("device_to_host", "host_to_device"):
            raise SpecError(f"{where}: direction must be device_to_host or host_to_device")
        message = Message(
            name=_require(entry, "name", where),
            id=int(_require(entry, "id", where)),
            direction=direction,
            doc=entry.get("doc", ""),
            fields=_parse_fields(entry.get("fields", []), where),
        )
        if not 1 <= message.id <= 0xFF:
            raise SpecError(f"{where}: id must be 1..255")
        if message.fixed_size > protocol["max_payload"]:
            raise SpecError(f"{where}: payload is longer than max_payload")
        messages.append(message)
    ids = [m.id for m in messages]
    if len(set(ids)) != len(ids):
        raise SpecError(f"{origin}: two messages share an id")
    records = tuple(
        Record(
            name=r["name"],
            version=int(r["version"]),
            eeprom_address=int(r["eeprom_address"]),
            fields=_parse_fields(r["fields"], f"{origin}: record {r['name']}"),
        )
        for r in data.get("records", [])
    )
    return ProtocolSpec(
        version=int(protocol["version"]),
        max_payload=int(protocol["max_payload"]),
        default_rate_hz=int(protocol["default_rate_hz"]),
        min_rate_hz=int(protocol["min_rate_hz"]),
        status_period_ms=int(protocol["status_period_ms"]),
        default_baud=int(protocol["default_baud"]),
        tare_default_samples=int(protocol["tare_default_samples"]),
        max_rate_by_baud={int(b["baud"]): int(b["max_rate_hz"]) for b in data["baud_rates"]},
        boards={b["name"]: int(b["id"]) for b in data["boards"]},
        calibration_models={m["name"]: int(m["id"]) for m in data["calibration_models"]},
        results=tuple(ResultCode(r["name"], int(r["code"]), r["text"]) for r in data["results"]),
        messages=tuple(messages),
        records=records,
        schema_hash=binascii.crc32(canonical_text(data).encode()),
        firmware_version=_parse_version(_require(data, "firmware", origin)["version"], origin),
        sampler=_parse_sampler(_require(data, "sampler", origin), f"{origin}: [sampler]"),
        tx_ring_bytes=int(_require(buffers, "tx_ring_bytes", f"{origin}: [buffers]")),
        control_queue_length=int(
            _require(buffers, "control_queue_length", f"{origin}: [buffers]")),
    )


def _parse_sampler(table: dict, where: str) -> SamplerTiming:
    prescalers = tuple(int(p) for p in _require(table, "timer1_prescalers", where))
    if not prescalers or list(prescalers) != sorted(set(prescalers)) or prescalers[0] < 1:
        raise SpecError(f"{where}: timer1_prescalers must be rising and positive")
    return SamplerTiming(
        f_cpu_hz=int(_require(table, "f_cpu_hz", where)),
        timer1_prescalers=prescalers,
        timer1_max_count=int(_require(table, "timer1_max_count", where)),
    )


def version_text(version: tuple[int, ...]) -> str:
    """MAJOR.MINOR.PATCH, as the spec writes a firmware version and HELLO carries it."""
    return ".".join(str(part) for part in version)


def _parse_version(text: str, origin: str) -> tuple[int, int, int]:
    parts = str(text).split(".")
    if len(parts) != 3 or not all(p.isdigit() and int(p) < 256 for p in parts):
        raise SpecError(f"{origin}: [firmware] version must be MAJOR.MINOR.PATCH, got {text!r}")
    return int(parts[0]), int(parts[1]), int(parts[2])


def load_spec(path: Path | None = None) -> ProtocolSpec:
    """Read and validate the spec; raises SpecError with a clear message when it is unusable."""
    spec_path = path or default_spec_path()
    try:
        data = tomllib.loads(spec_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpecError(f"protocol spec not found at {spec_path}") from None
    except tomllib.TOMLDecodeError as error:
        raise SpecError(f"{spec_path}: not valid TOML: {error}") from None
    return parse_spec(data, str(spec_path))
