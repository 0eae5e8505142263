"""Firmware figures measured in simavr (cycle-exact, so repeatable on a shared machine).

    .venv/bin/python bench/firmware_bench.py

Prints JSON lines:
- cycles per sample (ISR plus loop): busy and interrupt cycles at two rates, side by side in one
  run; the marginal cost per sample is their difference divided by the extra samples, which
  removes the fixed cost of STATUS frames and the idle loop;
- the highest rate sustained with zero drops at 1 Mbaud, searched with the `UNLOCK_RATE=1`
  build (whose SET_RATE ceiling is lifted), from the decoded UART output of unpaced runs.

Needs `make -C firmware all sim` and `make -C firmware UNLOCK_RATE=1`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

from stiffgrip.protocol import Codec, FrameRejected, StreamDecoder, load_spec

REPO = Path(__file__).resolve().parents[1]
RUNNER = REPO / "firmware" / "build" / "sim" / "sg_simavr"
ELF = REPO / "firmware" / "build" / "uno" / "firmware.elf"
UNLOCKED_ELF = REPO / "firmware" / "build" / "uno-unlocked" / "firmware.elf"


def eeprom_with_rate(codec: Codec, rate_hz: int) -> bytes:
    """A blank EEPROM image holding only a settings record with the given boot rate."""
    image = bytearray(b"\xff" * 1024)
    record = codec.spec.record("settings_record")
    data = codec.record_bytes(record, {"rate_hz": rate_hz, "stream_at_boot": 1})
    image[record.eeprom_address : record.eeprom_address + len(data)] = data
    return bytes(image)


def run_unpaced(elf: Path, codec: Codec, rate_hz: int, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        eeprom = Path(folder) / "eeprom.bin"
        eeprom.write_bytes(eeprom_with_rate(codec, rate_hz))
        log = Path(folder) / "uart.bin"
        result = subprocess.run(
            [str(RUNNER), "--elf", str(elf), "--unpaced", "--run-for", str(seconds),
             "--voltage-mv", "2000", "--eeprom", str(eeprom), "--uart-log", str(log)],
            capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL, check=True,
        )
        stats = json.loads(result.stdout.strip().splitlines()[-1])
        stream = log.read_bytes()
    decoder = StreamDecoder(codec)
    samples, statuses = [], []
    for item in decoder.feed(stream):
        if isinstance(item, FrameRejected):
            continue
        if item.name == "FORCE_SAMPLE":
            samples.append(item.fields["t_us"])
        elif item.name == "STATUS":
            statuses.append(item.fields)
    gaps = {b - a for a, b in zip(samples, samples[1:])}
    last = statuses[-1] if statuses else {}
    return {
        "rate_hz": rate_hz,
        "samples_sent": len(samples),
        "samples_taken": last.get("samples_taken", 0),
        "dropped_tx": last.get("samples_dropped_tx", -1),
        "overruns": last.get("sample_overruns", -1),
        "distinct_gaps_us": sorted(gaps)[:5],
        "rejected_frames": decoder.frames_rejected,
        "busy_cycles": stats["busy_cycles"],
        "isr_cycles": stats["isr_cycles"],
        "cycles": stats["cycles"],
    }


def zero_drops(run: dict, seconds: float) -> bool:
    return (run["dropped_tx"] == 0 and run["overruns"] == 0 and run["rejected_frames"] == 0
            and run["samples_sent"] >= 0.95 * run["rate_hz"] * seconds
            and len(run["distinct_gaps_us"]) <= 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per run")
    args = parser.parse_args()
    codec = Codec(load_spec())
    low, high = (run_unpaced(ELF, codec, rate, args.seconds) for rate in (1000, 5000))
    extra = high["samples_taken"] - low["samples_taken"]
    print(json.dumps({
        "bench": "firmware_cycles_per_sample",
        "busy_cycles_per_sample_marginal": round((high["busy_cycles"] - low["busy_cycles"]) / extra),
        "isr_cycles_per_sample_marginal": round((high["isr_cycles"] - low["isr_cycles"]) / extra),
        "busy_fraction_at_1khz": round(low["busy_cycles"] / low["cycles"], 4),
        "busy_fraction_at_5khz": round(high["busy_cycles"] / high["cycles"], 4),
        "cycles_per_sample_budget_at_5khz": 16_000_000 // 5000,
        "zero_drops_at_5khz": zero_drops(high, args.seconds),
    }))
    best = 0
    search = []
    for rate in (5000, 5500, 6000, 6250, 6500, 7000, 8000, 9000, 10000):
        run = run_unpaced(UNLOCKED_ELF, codec, rate, args.seconds)
        ok = zero_drops(run, args.seconds)
        search.append({"rate_hz": rate, "zero_drops": ok, "dropped_tx": run["dropped_tx"],
                       "overruns": run["overruns"]})
        if not ok:
            break
        best = rate
    print(json.dumps({"bench": "firmware_max_rate_1mbaud", "max_zero_drop_rate_hz": best,
                      "target_hz": 5000, "search": search}))


if __name__ == "__main__":
    main()
