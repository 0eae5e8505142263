"""Firmware figures measured in simavr (cycle-exact, so repeatable on a shared machine).

    .venv/bin/python bench/firmware_bench.py [--seconds 1] [--inputs noisy,ramp,noise] [--no-search]

Prints JSON lines:
- `firmware_size`: flash and static RAM of the release (uno) build;
- `firmware_cycles_per_sample`, once per calibration case (uncalibrated, counts_polynomial,
  conductance_polynomial; the record is written into the EEPROM image) and input: busy and
  interrupt cycles per sample at 1 kHz and 5 kHz, each the run's total over its conversions, and
  the marginal cost per sample, (5 kHz - 1 kHz) / extra conversions, which removes the fixed cost
  of STATUS frames and the millis tick; whether 5 kHz ran with zero drops; and, for calibrated
  cases, the hit rate of the firmware's counts -> force_mn memo at 5 kHz;
- `firmware_max_rate_1mbaud`, once per case and input: the highest rate sustained with zero
  drops at 1 Mbaud, searched upwards with the `UNLOCK_RATE=1` build (whose SET_RATE ceiling is
  lifted; its ADC runs at /64), from the decoded UART output of unpaced runs.

Inputs (ADC0, from the runner's --waveform file; seeded, so every run sees the same samples):
- `constant`: 2000 mV, no noise (409 counts every sample);
- `noisy`: 2000 mV plus Gaussian noise of 5 mV (about 1 count) drawn twice per sample period:
  a FlexiForce at rest behind its RC filter, as the ADC sees it;
- `ramp`: 0 to 5000 mV in 1 s and back (every count for about 5 samples at 5 kHz), plus the same
  noise: a slow squeeze;
- `triangle`: 300 to 4700 mV and back every 50 ms (about 7 counts per sample at 5 kHz);
- `noise`: uniform over 0..5000 mV, new every half period: the worst case, every sample a new
  count, so the memo almost never hits and every sample pays the float calibration.

The memo hit rate is modelled, not measured: the firmware does not report it, so the bench
replays the streamed `raw_counts` through the same direct-mapped memo (SG_CALIB_MEMO_SIZE slots,
read from firmware/core/sg_calib.h; slot = counts % size; empty at boot). With zero drops that
is every sample the firmware converted after boot.

`isr_cycles` counts every instruction run with the I flag clear: ISR bodies, but also loop()'s
short cli() sections (the sleep check). simavr charges nothing for the 4-cycle interrupt
response, so a real board spends 4 more cycles per interrupt (about 19 per sample). `busy`
includes the sleep check after each wake-up that finds nothing to do (mostly the 17 UDRE
interrupts per frame, ~40 cycles each): that time is spent only while the CPU is otherwise idle,
so at saturation it shrinks, and the zero-drop rate is the figure that counts.

A sample counts as dropped when STATUS says so (samples_dropped_tx, sample_overruns), when the
t_us sequence has a gap, when a frame's seq skips, or when a frame is rejected.

Needs `make -C firmware all sim` and `make -C firmware UNLOCK_RATE=1`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import random
import re
import subprocess
import tempfile
from pathlib import Path

from stiffgrip.protocol import Codec, FrameRejected, StreamDecoder, load_spec, timer1_period_cycles

REPO = Path(__file__).resolve().parents[1]
RUNNER = REPO / "firmware" / "build" / "sim" / "sg_simavr"
ELF = REPO / "firmware" / "build" / "uno" / "firmware.elf"
UNLOCKED_ELF = REPO / "firmware" / "build" / "uno-unlocked" / "firmware.elf"
F_CPU = load_spec().sampler.f_cpu_hz
INPUT_MV = 2000
# Plausible coefficients for each model (newtons); tare below the 2000 mV reading (409 counts).
CALIBRATIONS: dict[str, dict | None] = {
    "uncalibrated": None,
    "counts_polynomial": {"model": 1, "tare_counts": 20, "c0": 0.05, "c1": 0.02,
                          "c2": 1.5e-5, "c3": -4.0e-9},
    "conductance_polynomial": {"model": 2, "tare_counts": 20, "c0": 0.05, "c1": 12.5,
                               "c2": -0.75, "c3": 0.031},
}
SEARCH_RATES = (4000, 4500, 5000, 5500, 6000, 6500, 7000, 8000, 9000, 10000)
INPUTS = ("constant", "noisy", "ramp", "triangle", "noise")
VCC_MV = 5000
NOISE_MV = 5.0
SEED = 1234
CALIB_H = REPO / "firmware" / "core" / "sg_calib.h"


def eeprom_image(codec: Codec, rate_hz: int, calibration: dict | None) -> bytes:
    """A blank EEPROM holding a settings record (boot rate, streaming) and maybe a calibration."""
    image = bytearray(b"\xff" * 1024)
    records = [("settings_record", {"rate_hz": rate_hz, "stream_at_boot": 1})]
    if calibration is not None:
        records.append(("calibration_record", {"sensor_id": 1, "created_unix": 0, **calibration}))
    for name, fields in records:
        record = codec.spec.record(name)
        data = codec.record_bytes(record, fields)
        image[record.eeprom_address : record.eeprom_address + len(data)] = data
    return bytes(image)


def waveform(kind: str, seconds: float, rate_hz: int) -> str | None:
    """`t_seconds millivolts` lines for the runner's --waveform; None for the constant input."""
    if kind == "constant":
        return None
    rng = random.Random(SEED)
    step_s = 0.5 / max(rate_hz, 1000)  # twice per sample period
    lines, n = [], 0
    while (t := n * step_s) <= seconds + 0.01:
        if kind == "noisy":
            mv = INPUT_MV + rng.gauss(0.0, NOISE_MV)
        elif kind == "ramp":
            phase = t % 2.0
            mv = VCC_MV * (phase if phase < 1.0 else 2.0 - phase) + rng.gauss(0.0, NOISE_MV)
        elif kind == "triangle":
            phase = (t % 0.05) / 0.05
            mv = 300 + 4400 * (phase * 2 if phase < 0.5 else 2 - phase * 2)
        elif kind == "noise":
            mv = rng.uniform(0.0, VCC_MV)
        else:
            raise ValueError(kind)
        lines.append(f"{t:.7f} {min(max(mv, 0.0), VCC_MV):.1f}")
        n += 1
    return "\n".join(lines) + "\n"


def memo_size() -> int:
    match = re.search(r"#define SG_CALIB_MEMO_SIZE (\d+)", CALIB_H.read_text())
    return int(match.group(1)) if match else 0


def memo_hit_rate(counts: list[int], size: int) -> float | None:
    """The firmware's direct-mapped counts -> force_mn memo replayed over the streamed counts."""
    if not counts or size == 0:
        return None
    slots: list[int | None] = [None] * size
    hits = 0
    for c in counts:
        slot = c % size
        if slots[slot] == c:
            hits += 1
        else:
            slots[slot] = c
    return round(hits / len(counts), 4)


def run_unpaced(elf: Path, codec: Codec, rate_hz: int, seconds: float,
                calibration: dict | None, kind: str) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        eeprom = Path(folder) / "eeprom.bin"
        eeprom.write_bytes(eeprom_image(codec, rate_hz, calibration))
        log = Path(folder) / "uart.bin"
        # Nothing here opens the pty; --no-reset-on-open keeps a stranger that does (a port
        # scan) from resetting the board mid-run.
        command = [str(RUNNER), "--elf", str(elf), "--unpaced", "--run-for", str(seconds),
                   "--eeprom", str(eeprom), "--uart-log", str(log), "--no-reset-on-open"]
        wave_text = waveform(kind, seconds, rate_hz)
        if wave_text is not None:
            wave = Path(folder) / "wave.txt"
            wave.write_text(wave_text)
            command += ["--waveform", str(wave)]
        else:
            command += ["--voltage-mv", str(INPUT_MV)]
        result = subprocess.run(command, capture_output=True, text=True, timeout=600,
                                stdin=subprocess.DEVNULL, check=True)
        stats = json.loads(result.stdout.strip().splitlines()[-1])
        stream = log.read_bytes()
    decoder = StreamDecoder(codec)
    times, forces, counts, statuses, seqs = [], [], [], [], []
    for item in decoder.feed(stream):
        if isinstance(item, FrameRejected):
            continue
        seqs.append(item.seq)
        if item.name == "FORCE_SAMPLE":
            times.append(item.fields["t_us"])
            forces.append(item.fields["force_mn"])
            counts.append(item.fields["raw_counts"])
        elif item.name == "STATUS":
            statuses.append(item.fields)
    period = timer1_period_cycles(rate_hz)
    # t_us steps by period/16 us with the fraction carried: a gap of k periods means k-1 lost.
    lost_in_gaps = sum(max(0, round(((b - a) % 2**32) * 16 / period) - 1)
                       for a, b in itertools.pairwise(times))
    seq_gaps = sum((b - a - 1) % 256 for a, b in itertools.pairwise(seqs))
    last = statuses[-1] if statuses else {}
    conversions = stats["adc_conversions"]
    return {
        "rate_hz": rate_hz,
        "conversions": conversions,
        "samples_sent": len(times),
        "dropped_tx": last.get("samples_dropped_tx", -1),
        "overruns": last.get("sample_overruns", -1),
        "lost_in_gaps": lost_in_gaps,
        "seq_gaps": seq_gaps,
        # The lone delimiter sent at boot (PROTOCOL.md, Boot) decodes as one `empty` reject.
        "rejected_frames": decoder.frames_rejected - min(decoder.rejected.get("empty", 0), 1),
        "calibrated_forces": sum(1 for f in forces if f != -2**31),
        "memo_hit_rate": memo_hit_rate(counts, memo_size()) if calibration else None,
        "distinct_counts": len(set(counts)),
        "busy_cycles": stats["busy_cycles"],
        "isr_cycles": stats["isr_cycles"],
        "cycles": stats["cycles"],
    }


def zero_drops(run: dict) -> bool:
    # The last few conversions may still be in the rings when the run stops.
    return (run["dropped_tx"] == 0 and run["overruns"] == 0 and run["lost_in_gaps"] == 0
            and run["seq_gaps"] == 0 and run["rejected_frames"] == 0
            and run["samples_sent"] >= run["conversions"] - 20)


def per_sample(run: dict, key: str) -> int:
    return round(run[key] / max(run["conversions"], 1))


def firmware_size(elf: Path) -> dict:
    sections = {}
    for line in subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    text, data, bss = (sections.get(s, 0) for s in (".text", ".data", ".bss"))
    return {"flash_bytes": text + data, "ram_static_bytes": data + bss, "data": data, "bss": bss}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per run")
    parser.add_argument("--inputs", default=",".join(INPUTS),
                        help=f"comma-separated ADC0 inputs, of {', '.join(INPUTS)}")
    parser.add_argument("--cases", default=",".join(CALIBRATIONS),
                        help=f"comma-separated calibration cases, of {', '.join(CALIBRATIONS)}")
    parser.add_argument("--no-search", action="store_true", help="skip the max-rate search")
    args = parser.parse_args()
    inputs = [i for i in args.inputs.split(",") if i]
    cases = [c for c in args.cases.split(",") if c]
    for name in inputs:
        if name not in INPUTS:
            parser.error(f"unknown input {name!r}")
    for name in cases:
        if name not in CALIBRATIONS:
            parser.error(f"unknown case {name!r}")
    codec = Codec(load_spec())
    print(json.dumps({"bench": "firmware_size", "elf": str(ELF.relative_to(REPO)),
                      "flash_limit": 32256, "ram_limit": 2048 - 512,
                      "memo_slots": memo_size(), **firmware_size(ELF)}), flush=True)
    for case, kind in itertools.product(cases, inputs):
        calibration = CALIBRATIONS[case]
        low, high = (run_unpaced(ELF, codec, rate, args.seconds, calibration, kind)
                     for rate in (1000, 5000))
        extra = max(high["conversions"] - low["conversions"], 1)

        def marginal(key: str, low: dict = low, high: dict = high, extra: int = extra) -> int:
            return round((high[key] - low[key]) / extra)

        print(json.dumps({
            "bench": "firmware_cycles_per_sample",
            "case": case,
            "input": kind,
            "busy_cycles_per_sample_1khz": per_sample(low, "busy_cycles"),
            "busy_cycles_per_sample_5khz": per_sample(high, "busy_cycles"),
            "busy_cycles_per_sample_marginal": marginal("busy_cycles"),
            "isr_cycles_per_sample_1khz": per_sample(low, "isr_cycles"),
            "isr_cycles_per_sample_5khz": per_sample(high, "isr_cycles"),
            "isr_cycles_per_sample_marginal": marginal("isr_cycles"),
            "busy_fraction_at_1khz": round(low["busy_cycles"] / low["cycles"], 4),
            "busy_fraction_at_5khz": round(high["busy_cycles"] / high["cycles"], 4),
            "cycles_per_sample_budget_at_5khz": F_CPU // 5000,
            "calibrated_forces_5khz": high["calibrated_forces"],
            "memo_hit_rate_5khz": high["memo_hit_rate"],
            "distinct_counts_5khz": high["distinct_counts"],
            "zero_drops_at_5khz": zero_drops(high),
            "run_5khz": {k: high[k] for k in ("conversions", "samples_sent", "dropped_tx",
                                              "overruns", "lost_in_gaps", "seq_gaps")},
        }), flush=True)
        if args.no_search:
            continue
        best, search = 0, []
        for rate in SEARCH_RATES:
            run = run_unpaced(UNLOCKED_ELF, codec, rate, args.seconds, calibration, kind)
            ok = zero_drops(run)
            search.append({"rate_hz": rate, "zero_drops": ok, "dropped_tx": run["dropped_tx"],
                           "overruns": run["overruns"], "lost_in_gaps": run["lost_in_gaps"],
                           "busy_fraction": round(run["busy_cycles"] / run["cycles"], 4),
                           "memo_hit_rate": run["memo_hit_rate"]})
            if not ok:
                break
            best = rate
        print(json.dumps({"bench": "firmware_max_rate_1mbaud", "case": case, "input": kind,
                          "max_zero_drop_rate_hz": best, "target_hz": 5000,
                          "searched_hz": [SEARCH_RATES[0], SEARCH_RATES[-1]],
                          "search": search}), flush=True)


if __name__ == "__main__":
    main()
