"""`stiffgrip monitor`: watch the force board live.

    stiffgrip monitor --port sim:firmware              # a status line a few times a second
    stiffgrip monitor --port /dev/ttyACM0 --rate 2000
    stiffgrip monitor --port sim:firmware --json --count 200   # one JSON line per sample

With --json, stdout carries one line per sample
{"t_mcu_us": ..., "t_host_s": ..., "raw_counts": ..., "force_n": ...} and a final line
{"stats": {...}}. Ctrl-C (or SIGTERM) ends the run cleanly, with the final statistics; a
second one aborts at once.

When the board's port goes away (a pulled cable), stderr says so at once and the link tries
to reconnect; it says when the board is back. A run that ends without the board exits 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any, TextIO

from ..link import (
    CommandRefused,
    ForceLink,
    ForceSample,
    HandshakeTimeout,
    LinkError,
    PortUnavailable,
    ProtocolMismatch,
    TransportClosed,
)
from ..link_opening import open_link
from ..protocol import version_text
from . import arguments
from .errors import CliError
from .serving import stop_on_signals

STATUS_PERIOD_S = 0.25
READ_WAIT_S = 0.05
EXIT_BOARD_LOST = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "monitor", description=__doc__,
        help="show live force samples and link health")
    parser.add_argument(
        "--port", required=True, help="serial device (/dev/ttyACM0) or sim:firmware, sim:simavr"
    )
    parser.add_argument("--baud", type=arguments.number(int, above=0), default=1_000_000,
                        help="UART baud (default 1000000)")
    parser.add_argument("--rate", type=arguments.number(int, above=0),
                        help="set the sample rate first, in Hz")
    parser.add_argument("--json", action="store_true", help="one JSON line per sample")
    parser.add_argument("--count", type=arguments.number(int, at_least=0),
                        help="stop after this many samples")
    parser.add_argument("--seconds", type=arguments.number(at_least=0),
                        help="stop after this many seconds")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.count is not None and args.count < 0:
        raise CliError("--count must be 0 or more")
    if args.seconds is not None and args.seconds < 0:
        raise CliError("--seconds must be 0 or more")
    link = _open(args.port, args.baud)
    out = sys.stdout
    lost_s: float | None = None
    try:
        _prepare(link, args.rate)
        link.start()
        with stop_on_signals() as stop:  # Ctrl-C is how an open-ended monitor ends
            lost_s = _monitor(link, out, args, stop)
    except KeyboardInterrupt:
        pass  # a second Ctrl-C, or one before the monitoring began: report and exit
    except BrokenPipeError:
        return 0  # the reader of our output went away (| head): nothing left to tell
    except LinkError as error:
        _final_report(link, out, args.json)
        raise CliError(f"the link failed: {error}; check the board and its cable",
                       EXIT_BOARD_LOST) from None
    finally:
        link.close()
    _final_report(link, out, args.json)
    if lost_s is not None:
        raise CliError(f"the board's port {args.port} went away {lost_s:.1f} s before the end "
                       "and did not come back; check its USB cable", EXIT_BOARD_LOST)
    return 0


def _open(port: str, baud: int) -> ForceLink:
    try:
        return open_link(port, baud)
    except PortUnavailable as error:
        raise CliError(str(error)) from None
    except HandshakeTimeout as error:
        raise CliError(str(error)) from None
    except ProtocolMismatch as error:
        raise CliError(str(error)) from None
    except LinkError as error:
        raise CliError(f"could not open the force link on {port}: {error}") from None


def _prepare(link: ForceLink, rate_hz: int | None) -> None:
    spec = link.spec
    board_baud = link.board.baud if link.board is not None else spec.default_baud
    max_rate_hz = spec.max_rate_by_baud.get(board_baud, max(spec.max_rate_by_baud.values()))
    if rate_hz is not None and not spec.min_rate_hz <= rate_hz <= max_rate_hz:
        link.close()
        raise CliError(
            f"--rate {rate_hz} Hz is outside what the board accepts at {board_baud} baud: "
            f"use {spec.min_rate_hz} to {max_rate_hz} Hz"
        )
    try:
        if rate_hz is not None:
            link.set_rate(rate_hz)
        if link.board is not None and not link.board.streaming:
            link.start_stream()
    except CommandRefused as error:
        link.close()
        raise CliError(
            f"{error}; the board accepts {spec.min_rate_hz} to {max_rate_hz} Hz "
            f"at {board_baud} baud"
        ) from None


def _monitor(link: ForceLink, out: TextIO, args: argparse.Namespace,
             stop: threading.Event) -> float | None:
    """Read and show until the count or the time is reached, or `stop` is set; returns how
    long ago (s) the board's port went away, if it is gone at the end (None: it is there)."""
    started_s = time.monotonic()
    lost_at_s: float | None = None
    deadline_s = None if args.seconds is None else started_s + args.seconds
    remaining = args.count
    next_status_s = started_s
    latest: ForceSample | None = None
    while remaining != 0 and not stop.is_set():
        now_s = time.monotonic()
        if deadline_s is not None and now_s >= deadline_s:
            break
        connected = link.connected
        if not connected and lost_at_s is None:
            lost_at_s = now_s
            print(f"stiffgrip monitor: the board's port {args.port} is gone; trying to "
                  "reconnect", file=sys.stderr, flush=True)
        elif connected and lost_at_s is not None:
            print(f"stiffgrip monitor: the board is back after {now_s - lost_at_s:.1f} s",
                  file=sys.stderr, flush=True)
            lost_at_s = None
        wait_s = (
            READ_WAIT_S if deadline_s is None else max(0.0, min(READ_WAIT_S, deadline_s - now_s))
        )
        samples = link.read_samples(max_count=remaining, timeout_s=wait_s)
        if samples:
            latest = samples[-1]
            if remaining is not None:
                remaining -= len(samples)
            if args.json:
                out.write("".join(_sample_line(sample) for sample in samples))
                out.flush()
        if not args.json and time.monotonic() >= next_status_s:
            next_status_s += STATUS_PERIOD_S
            _status_line(link, latest, out, lost=lost_at_s is not None)
    return None if lost_at_s is None else time.monotonic() - lost_at_s


def _sample_line(sample: ForceSample) -> str:
    return (
        json.dumps(
            {
                "t_mcu_us": sample.t_mcu_us,
                "t_host_s": round(sample.t_host_s, 6),
                "raw_counts": sample.raw_counts,
                "force_n": sample.force_n,
            }
        )
        + "\n"
    )


def _status_line(link: ForceLink, latest: ForceSample | None, out: TextIO,
                 lost: bool = False) -> None:
    stats = link.stats
    status = stats.status or {}
    rate = ("--" if stats.sample_rate_hz is None or lost
            else f"{stats.sample_rate_hz:7.1f}")
    if latest is None:
        force = "--"
    elif latest.force_n is None:
        force = f"uncalibrated ({latest.raw_counts} counts)"
    else:
        force = f"{latest.force_n:8.3f} N ({latest.raw_counts} counts)"
    device_drops = status.get("samples_dropped_tx", 0) + status.get("sample_overruns", 0)
    text = (
        f"rate {rate} Hz | lost {stats.lost_samples} samples, {stats.lost_frames} frames | "
        f"drops board {device_drops} host {stats.queue_overflows} | force {force} | "
        f"link {'LOST (reconnecting)' if lost else _health(link)}"
    )
    if out.isatty():
        out.write("\r\x1b[K" + text)
    else:
        out.write(text + "\n")
    out.flush()


def _health(link: ForceLink) -> str:
    stats = link.stats
    problems = []
    if stats.frames_rejected:
        problems.append(f"{stats.frames_rejected} rejected")
    if stats.reconnects:
        problems.append(f"{stats.reconnects} reconnects")
    if stats.board_resets:
        problems.append(f"{stats.board_resets} board resets")
    return "ok" if not problems else ", ".join(problems)


def _final_report(link: ForceLink, out: TextIO, as_json: bool) -> None:
    summary: dict[str, Any] = link.stats.as_dict()
    if link.board is not None:
        summary["board"] = link.board.board
        summary["firmware"] = version_text(link.board.firmware_version)
    try:
        if as_json:
            out.write(json.dumps({"stats": summary}) + "\n")
        else:
            if out.isatty():
                out.write("\n")
            out.write(
                f"received {summary['samples_received']} samples, lost "
                f"{summary['lost_samples']} samples and {summary['lost_frames']} frames, "
                f"{summary['frames_rejected']} frames rejected, "
                f"{summary['reconnects']} reconnects, {summary['board_resets']} board resets\n"
            )
        out.flush()
    except (BrokenPipeError, TransportClosed):
        pass
