"""Generate the firmware's C++ protocol header from the spec.

    python -m stiffgrip.protocol.generate            # write firmware/core/protocol_generated.h
    python -m stiffgrip.protocol.generate --check    # exit 1 when the committed header is stale

The header holds every constant and id, and for each message and EEPROM record a plain struct
with explicit little-endian encode/decode functions (no packed-struct casts, so it is the same on
AVR and on the host).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .spec import BYTES_TYPE, FIELD_CPP_TYPES, Field, ProtocolSpec, load_spec

REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_HEADER = REPO_ROOT / "firmware" / "core" / "protocol_generated.h"
PROTOCOL_DOC = REPO_ROOT / "protocol" / "PROTOCOL.md"
TABLE_BEGIN = "<!-- BEGIN GENERATED MESSAGE TABLE -->"
TABLE_END = "<!-- END GENERATED MESSAGE TABLE -->"


def _snake(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _struct_block(type_name: str, fields: tuple[Field, ...], max_payload: int) -> list[str]:
    lines = [f"struct {type_name} {{"]
    for field in fields:
        comment = f"  // {field.doc}" if field.doc else ""
        if field.type == BYTES_TYPE:
            lines.append(f"    uint8_t {field.name}_length;")
            lines.append(f"    uint8_t {field.name}[{max_payload}];{comment}")
        else:
            lines.append(f"    {FIELD_CPP_TYPES[field.type]} {field.name};{comment}")
    if not fields:
        lines.append("    uint8_t unused;")
    lines.append("};")
    return lines


def _encode_block(prefix: str, type_name: str, fields: tuple[Field, ...]) -> list[str]:
    lines = [
        f"// Writes the payload into out (room for {prefix.upper()}_MAX_SIZE bytes);"
        " returns its length.",
        f"static inline uint8_t {prefix}_encode(const {type_name}* m, uint8_t* out) {{",
        "    uint8_t n = 0;",
    ]
    if not fields:
        lines.append("    (void)m; (void)out;")
    for field in fields:
        if field.type == BYTES_TYPE:
            lines.append(f"    for (uint8_t i = 0; i < m->{field.name}_length; ++i) "
                         f"out[n++] = m->{field.name}[i];")
        else:
            lines.append(f"    n += sg_put_{field.type}(out + n, m->{field.name});")
    lines += ["    return n;", "}"]
    return lines


def _decode_block(prefix: str, type_name: str, fields: tuple[Field, ...], fixed: int) -> list[str]:
    has_tail = bool(fields) and fields[-1].type == BYTES_TYPE
    condition = f"length < {fixed}" if has_tail else f"length != {fixed}"
    lines = [
        "// Reads a payload; returns false when its length does not match the definition.",
        f"static inline bool {prefix}_decode(const uint8_t* in, uint8_t length, {type_name}* m) {{",
    ]
    if not (has_tail and fixed == 0):
        lines.append(f"    if ({condition}) return false;")
    lines.append("    uint8_t n = 0;")
    if not fields:
        lines.append("    (void)in; (void)m; (void)n;")
    for field in fields:
        if field.type == BYTES_TYPE:
            lines.append(f"    m->{field.name}_length = (uint8_t)(length - n);")
            lines.append(f"    for (uint8_t i = 0; i < m->{field.name}_length; ++i) "
                         f"m->{field.name}[i] = in[n + i];")
        else:
            lines.append(f"    m->{field.name} = sg_get_{field.type}(in + n); "
                         f"n += {field.size};")
    lines += ["    return true;", "}"]
    return lines


HELPERS = """\
static inline uint8_t sg_put_u8(uint8_t* p, uint8_t v) { p[0] = v; return 1; }
static inline uint8_t sg_put_u16(uint8_t* p, uint16_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); return 2;
}
static inline uint8_t sg_put_u32(uint8_t* p, uint32_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
    return 4;
}
static inline uint8_t sg_put_i32(uint8_t* p, int32_t v) { return sg_put_u32(p, (uint32_t)v); }
static inline uint8_t sg_put_f32(uint8_t* p, float v) {
    uint32_t bits; memcpy(&bits, &v, 4); return sg_put_u32(p, bits);
}
static inline uint8_t sg_get_u8(const uint8_t* p) { return p[0]; }
static inline uint16_t sg_get_u16(const uint8_t* p) {
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static inline uint32_t sg_get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline int32_t sg_get_i32(const uint8_t* p) { return (int32_t)sg_get_u32(p); }
static inline float sg_get_f32(const uint8_t* p) {
    uint32_t bits = sg_get_u32(p); float v; memcpy(&v, &bits, 4); return v;
}
"""


def render_header(spec: ProtocolSpec) -> str:
    out = [
        "// GENERATED from protocol/messages.toml by `python -m stiffgrip.protocol.generate`.",
        "// Do not edit: change the spec and regenerate. A test fails when this file is stale.",
        "#pragma once",
        "#include <stdint.h>",
        "#include <string.h>",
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
    out += ["", HELPERS]
    for message in spec.messages:
        prefix = f"sg_{message.name.lower()}"
        type_name = f"{prefix}_t"
        size = message.fixed_size
        out.append(f"// {message.name} ({message.direction}): {message.doc}")
        out.append(f"#define {prefix.upper()}_SIZE {size}u")
        max_size = spec.max_payload if message.has_bytes_tail else size
        out.append(f"#define {prefix.upper()}_MAX_SIZE {max_size}u")
        out += _struct_block(type_name, message.fields, spec.max_payload)
        out += _encode_block(prefix, type_name, message.fields)
        out += _decode_block(prefix, type_name, message.fields, size)
        out.append("")
    for record in spec.records:
        prefix = f"sg_{record.name}"
        type_name = f"{prefix}_t"
        payload = sum(f.size for f in record.fields)
        out.append(f"// EEPROM record {record.name}: version byte, fields, crc16.")
        out.append(f"#define {prefix.upper()}_VERSION {record.version}u")
        out.append(f"#define {prefix.upper()}_ADDRESS {record.eeprom_address}u")
        out.append(f"#define {prefix.upper()}_FIELDS_SIZE {payload}u")
        out.append(f"#define {prefix.upper()}_SIZE {record.size}u")
        out.append(f"#define {prefix.upper()}_MAX_SIZE {payload}u")
        out += _struct_block(type_name, record.fields, spec.max_payload)
        out += _encode_block(prefix, type_name, record.fields)
        out += _decode_block(prefix, type_name, record.fields, payload)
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
