"""Generate the firmware's C++ protocol header from the spec.

    python -m stiffgrip.protocol.generate            # write firmware/core/protocol_generated.h
    python -m stiffgrip.protocol.generate --check    # exit 1 when the committed header is stale

The header holds every constant and id, and for each message and EEPROM record its field list,
which the hand-written firmware/core/sg_wire.h expands into a plain struct with explicit
little-endian encode/decode functions.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .spec import BYTES_TYPE, Field, ProtocolSpec, load_spec

REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_HEADER = REPO_ROOT / "firmware" / "core" / "protocol_generated.h"
PROTOCOL_DOC = REPO_ROOT / "protocol" / "PROTOCOL.md"
TABLE_BEGIN = "<!-- BEGIN GENERATED MESSAGE TABLE -->"
TABLE_END = "<!-- END GENERATED MESSAGE TABLE -->"


def _snake(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _payload_block(prefix: str, doc: str, fields: tuple[Field, ...], sizes: tuple[str, str],
                   field_lists: dict[tuple[Field, ...], str]) -> list[str]:
    """One message or record: its field list as an X-macro, then SG_PAYLOAD (sg_wire.h), which
    expands that into the struct and the encode/decode functions. A field list equal to an
    earlier one is written as that one's name."""
    upper = prefix.upper()
    fixed = tuple(f for f in fields if f.type != BYTES_TYPE)
    tail = [f.name for f in fields if f.type == BYTES_TYPE]
    lines = [f"// {doc}"] + [f"//   {f.name}: {f.doc}" for f in fields if f.doc]
    same = field_lists.get(fixed)
    if same is not None:
        lines.append(f"#define {upper}_FIELDS(X) {same}(X)")
    else:
        items = " ".join(f"X({f.type}, {f.name})" for f in fixed)
        lines.append(f"#define {upper}_FIELDS(X) {items}".rstrip())
        if fixed:
            field_lists[fixed] = f"{upper}_FIELDS"
    tail_list = "SG_NO_TAIL"
    if tail:
        tail_list = f"{upper}_TAIL"
        lines.append(f"#define {tail_list}(X) X({tail[0]})")
    lines.append(f"SG_PAYLOAD({prefix}, {upper}_FIELDS, {tail_list}, {sizes[0]}, {sizes[1]})")
    return lines


def render_header(spec: ProtocolSpec) -> str:
    sampler = spec.sampler
    out = [
        "// GENERATED from protocol/messages.toml by `python -m stiffgrip.protocol.generate`.",
        "// Do not edit: change the spec and regenerate. A test fails when this file is stale.",
        "// Each message and EEPROM record is a field list, X(type, name) per field in wire order,",
        "// which SG_PAYLOAD (sg_wire.h) turns into sg_<name>_t, sg_<name>_encode and",
        "// sg_<name>_decode. PROTOCOL.md lists every field with its meaning.",
        "#pragma once",
        "#include <stdint.h>",
        "",
        f"#define SG_PROTOCOL_VERSION {spec.version}u",
        f"#define SG_SCHEMA_HASH 0x{spec.schema_hash:08X}ul",
        f"#define SG_FIRMWARE_MAJOR {spec.firmware_version[0]}u",
        f"#define SG_FIRMWARE_MINOR {spec.firmware_version[1]}u",
        f"#define SG_FIRMWARE_PATCH {spec.firmware_version[2]}u",
        f"#define SG_MAX_PAYLOAD {spec.max_payload}u",
        f"#define SG_MAX_BODY {spec.max_body}u",
        "// COBS adds one byte per started 254-byte block.",
        f"#define SG_MAX_ENCODED {spec.max_body + (spec.max_body + 253) // 254}u",
        f"#define SG_DEFAULT_RATE_HZ {spec.default_rate_hz}u",
        f"#define SG_MIN_RATE_HZ {spec.min_rate_hz}u",
        f"#define SG_STATUS_PERIOD_MS {spec.status_period_ms}u",
        f"#define SG_DEFAULT_BAUD {spec.default_baud}ul",
        f"#define SG_TARE_DEFAULT_SAMPLES {spec.tare_default_samples}u",
        "",
        "// The MCU clock and Timer1 ([sampler]); sg_sampler_configure applies the period rule.",
        f"#define SG_F_CPU_HZ {sampler.f_cpu_hz}ul",
        "#define SG_TIMER1_PRESCALERS " + ", ".join(f"{p}u" for p in sampler.timer1_prescalers),
        f"#define SG_TIMER1_PRESCALER_COUNT {len(sampler.timer1_prescalers)}u",
        f"#define SG_TIMER1_MAX_COUNT {sampler.timer1_max_count}ul",
        "// The bounded output buffers ([buffers]).",
        f"#define SG_TX_RING_BYTES {spec.tx_ring_bytes}u",
        f"#define SG_CONTROL_QUEUE_LENGTH {spec.control_queue_length}u",
        "",
        "// Highest rate SET_RATE accepts for the baud the firmware is built for.",
        "#define SG_MAX_RATE_FOR_BAUD(baud) ( \\",
    ]
    for baud, rate in sorted(spec.max_rate_by_baud.items(), reverse=True):
        out.append(f"    (baud) == {baud}ul ? {rate}u : \\")
    out += ["    0u)", ""]
    for name, board_id in spec.boards.items():
        out.append(f"#define SG_BOARD_{_snake(name).upper()} {board_id}u")
    out.append("")
    for name, model_id in spec.calibration_models.items():
        out.append(f"#define SG_MODEL_{_snake(name).upper()} {model_id}u")
    out.append("")
    for result in spec.results:
        out.append(f"#define SG_RESULT_{result.name.upper()} {result.code}u  // {result.text}")
    out.append("")
    for message in spec.messages:
        out.append(f"#define SG_MSG_{message.name} 0x{message.id:02X}u")
    out.append("")
    # The sizes stand together, away from the field lists: one place to look them up.
    out.append("// Payload bytes of each message: the fixed fields, and the most it may carry.")
    for message in spec.messages:
        upper = f"SG_{message.name}"
        max_size = spec.max_payload if message.has_bytes_tail else message.fixed_size
        out.append(f"#define {upper}_SIZE {message.fixed_size}u")
        out.append(f"#define {upper}_MAX_SIZE {max_size}u")
    out.append("")
    out.append("// EEPROM records: version byte, fields, crc16 (FIELDS_SIZE counts the fields).")
    for record in spec.records:
        upper = f"SG_{record.name.upper()}"
        out.append(f"#define {upper}_VERSION {record.version}u")
        out.append(f"#define {upper}_ADDRESS {record.eeprom_address}u")
        out.append(f"#define {upper}_FIELDS_SIZE {sum(f.size for f in record.fields)}u")
        out.append(f"#define {upper}_SIZE {record.size}u")
    out += ["", '#include "sg_wire.h"', ""]
    field_lists: dict[tuple[Field, ...], str] = {}
    for message in spec.messages:
        upper = f"SG_{message.name}"
        out += _payload_block(f"sg_{message.name.lower()}",
                              f"{message.name} ({message.direction}): {message.doc}",
                              message.fields, (f"{upper}_SIZE", f"{upper}_MAX_SIZE"), field_lists)
        out.append("")
    for record in spec.records:
        upper = f"SG_{record.name.upper()}"
        out += _payload_block(f"sg_{record.name}", f"EEPROM record {record.name}.",
                              record.fields, (f"{upper}_FIELDS_SIZE", f"{upper}_FIELDS_SIZE"),
                              field_lists)
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def render_message_table(spec: ProtocolSpec) -> str:
    """The PROTOCOL.md section listing every message and field."""
    lines = [TABLE_BEGIN, ""]
    for message in spec.messages:
        arrow = "device -> host" if message.direction == "device_to_host" else "host -> device"
        size = f"{message.fixed_size}" + (" + data" if message.has_bytes_tail else "")
        lines.append(f"### `0x{message.id:02X}` {message.name} ({arrow}, payload {size} bytes)")
        lines.append("")
        lines.append(message.doc)
        lines.append("")
        if message.fields:
            lines.append("| field | type | meaning |")
            lines.append("|---|---|---|")
            for field in message.fields:
                lines.append(f"| `{field.name}` | {field.type} | {field.doc} |")
            lines.append("")
    lines.append("Result codes carried by NACK:")
    lines.append("")
    lines.append("| code | name | meaning |")
    lines.append("|---|---|---|")
    for result in spec.results:
        lines.append(f"| {result.code} | `{result.name}` | {result.text} |")
    lines += ["", TABLE_END]
    return "\n".join(lines)


def render_protocol_doc(spec: ProtocolSpec, current: str) -> str:
    start = current.index(TABLE_BEGIN)
    end = current.index(TABLE_END) + len(TABLE_END)
    return current[:start] + render_message_table(spec) + current[end:]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_HEADER)
    parser.add_argument("--check", action="store_true", help="fail when the file is stale")
    args = parser.parse_args(argv)
    spec = load_spec()
    outputs = {
        args.out: render_header(spec),
        PROTOCOL_DOC: render_protocol_doc(spec, PROTOCOL_DOC.read_text()),
    }
    stale = [p for p, text in outputs.items() if not p.exists() or p.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path} is stale: run python -m stiffgrip.protocol.generate", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(outputs[path])
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
