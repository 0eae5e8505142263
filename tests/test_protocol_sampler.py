"""The sampler timing and buffer sizes in protocol/messages.toml reach both sides: the generated
firmware header and stiffgrip.protocol; and the Python period rule is the firmware's."""

from __future__ import annotations

import re
import subprocess

import pytest

from conftest import REPO_ROOT
from stiffgrip.link.records import sample_period_us
from stiffgrip.protocol import SpecError, load_spec
from stiffgrip.protocol.sampler import sample_rate_millihertz, timer1_period_cycles, timer1_setting
from stiffgrip.protocol.spec import parse_spec, tomllib
from test_firmware_codec import build_harness

SPEC_TEXT = (REPO_ROOT / "protocol" / "messages.toml").read_text()
HEADER = (REPO_ROOT / "firmware" / "core" / "protocol_generated.h").read_text()
SPEC = load_spec()


def header_define(name: str) -> str:
    match = re.search(rf"^#define {name} (.+)$", HEADER, re.MULTILINE)
    assert match, f"{name} is not in protocol_generated.h"
    return match.group(1)


def header_number(name: str) -> int:
    return int(header_define(name).rstrip("ul"))


def test_spec_tables_reach_the_python_side() -> None:
    data = tomllib.loads(SPEC_TEXT)
    assert SPEC.tx_ring_bytes == data["buffers"]["tx_ring_bytes"]
    assert SPEC.control_queue_length == data["buffers"]["control_queue_length"]
    assert SPEC.sampler.f_cpu_hz == data["sampler"]["f_cpu_hz"]
    assert SPEC.sampler.timer1_prescalers == tuple(data["sampler"]["timer1_prescalers"])
    assert SPEC.sampler.timer1_max_count == data["sampler"]["timer1_max_count"]


def test_spec_values_reach_the_header() -> None:
    assert header_number("SG_TX_RING_BYTES") == SPEC.tx_ring_bytes
    assert header_number("SG_CONTROL_QUEUE_LENGTH") == SPEC.control_queue_length
    assert header_number("SG_F_CPU_HZ") == SPEC.sampler.f_cpu_hz
    assert header_number("SG_TIMER1_MAX_COUNT") == SPEC.sampler.timer1_max_count
    prescalers = tuple(int(p.strip().rstrip("u"))
                       for p in header_define("SG_TIMER1_PRESCALERS").split(","))
    assert prescalers == SPEC.sampler.timer1_prescalers
    assert header_number("SG_TIMER1_PRESCALER_COUNT") == len(prescalers)


def test_buffers_and_sampler_stay_out_of_the_schema_hash() -> None:
    data = tomllib.loads(SPEC_TEXT)
    data["buffers"]["control_queue_length"] += 1
    data["sampler"]["timer1_max_count"] //= 2
    changed = parse_spec(data)
    assert changed.schema_hash == SPEC.schema_hash
    assert changed.control_queue_length == SPEC.control_queue_length + 1


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("buffers"), "missing key 'buffers'"),
        (lambda d: d["buffers"].pop("tx_ring_bytes"), "tx_ring_bytes"),
        (lambda d: d["sampler"].update(timer1_prescalers=[8, 1]), "rising"),
        (lambda d: d["sampler"].pop("f_cpu_hz"), "f_cpu_hz"),
    ],
)
def test_bad_sampler_or_buffers_is_a_clear_error(mutate, message: str) -> None:
    data = tomllib.loads(SPEC_TEXT)
    mutate(data)
    with pytest.raises(SpecError, match=message):
        parse_spec(data, "messages.toml")


def test_period_rule_takes_the_first_prescaler_that_fits() -> None:
    sampler = SPEC.sampler
    for rate_hz in (1, 10, 30, 31, 244, 245, 1000, 3000, 65535):
        setting = timer1_setting(rate_hz)
        assert setting.ticks <= sampler.timer1_max_count
        assert setting.period_cycles <= sampler.f_cpu_hz // rate_hz
        earlier = sampler.timer1_prescalers[: sampler.timer1_prescalers.index(setting.prescaler)]
        assert all(sampler.f_cpu_hz // rate_hz // p > sampler.timer1_max_count for p in earlier)
    with pytest.raises(ValueError, match="at least 1 Hz"):
        timer1_setting(0)


def test_sample_period_us_is_the_timer1_period() -> None:
    cycles_per_us = SPEC.sampler.cycles_per_us
    for rate_hz in (10, 1000, 3000, 5000):
        assert sample_period_us(rate_hz) == timer1_period_cycles(rate_hz) / cycles_per_us


@pytest.mark.native
def test_python_period_rule_matches_the_firmware_at_every_rate() -> None:
    """Every rate the firmware's sg_sampler_configure takes (1..65535 Hz, the allowed rates
    among them): period, prescaler, OCR1A and the ACK's millihertz, in one harness run."""
    rates = range(1, 65536)
    script = "".join(f"period {rate}\n" for rate in rates)
    result = subprocess.run([str(build_harness())], input=script, capture_output=True,
                            text=True, check=True, timeout=120)
    answers = [line for line in result.stdout.splitlines() if line != "end"]
    assert len(answers) == len(rates)
    for rate, answer in zip(rates, answers, strict=True):
        setting = timer1_setting(rate)
        expected = (f"period {setting.period_cycles} {setting.prescaler} {setting.ocr} "
                    f"{sample_rate_millihertz(setting.period_cycles)}")
        assert answer == expected, f"{rate} Hz"
