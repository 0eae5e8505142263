"""Host decode throughput of the whole force-link reader on one core, in frames per second.

    .venv/bin/python bench/link_bench.py [--frames 300000] [--chunk 65536] [--repeats 5]

A recorded stream of FORCE_SAMPLE frames (1 kHz time stamps, with a STATUS every 200) goes
through ForceLink's reader: StreamDecoder, seq and t_us accounting, clock mapping and the
bounded queue; then again with read_samples() after every chunk, which builds every
ForceSample object, as a consumer would. Prints
one JSON line with the best of `repeats` runs, and the bare StreamDecoder for comparison.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from stiffgrip.link import ForceLink, Transport
from stiffgrip.protocol import Codec, StreamDecoder, load_spec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from link_helpers import hello_frame, sample_frame  # the tests' frame builders


class _Replay(Transport):
    def __init__(self, chunks: list[bytes]) -> None:
        super().__init__("replay")
        self._chunks = list(chunks)

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        return self._chunks.pop(0) if self._chunks else b""

    def _write(self, data: bytes) -> None:
        pass


def build_stream(codec: Codec, frames: int) -> tuple[bytes, bytes]:
    """The board's boot HELLO, and `frames` samples at 1 kHz with a STATUS every 200."""
    status = dict.fromkeys((f.name for f in codec.spec.message("STATUS").fields), 0)
    status["sample_rate_hz"] = 1000
    pieces = []
    seq = 1
    for index in range(frames):
        if index % 200 == 199:
            pieces.append(codec.encode("STATUS", seq, **status))
            seq = (seq + 1) & 0xFF
        pieces.append(sample_frame(codec, seq, index * 1000, index % 1024, index * 7 - 5000))
        seq = (seq + 1) & 0xFF
    return hello_frame(codec, seq=0), b"".join(pieces)


def link_rate(hello: bytes, stream: bytes, frames: int, chunk: int, take: bool) -> float:
    """Frames/s through the reader; with `take`, also building every ForceSample object."""
    chunks = [stream[offset : offset + chunk] for offset in range(0, len(stream), chunk)]
    link = ForceLink(lambda: _Replay([hello]), queue_size=frames)
    link.open()
    started = time.perf_counter()
    for piece in chunks:
        link._accounting.receive(piece, time.monotonic())  # the reader's step, minus the read
        if take:
            link.read_samples()
    elapsed = time.perf_counter() - started
    stats = link.stats
    assert stats.samples_received == frames and stats.lost_samples == 0, stats
    assert stats.lost_frames == 0, stats
    link.close()
    return frames / elapsed


def decoder_rate(codec: Codec, stream: bytes, frames: int, chunk: int) -> float:
    decoder = StreamDecoder(codec)
    started = time.perf_counter()
    for offset in range(0, len(stream), chunk):
        for _ in decoder.feed(stream[offset : offset + chunk]):
            pass
    return frames / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300_000)
    parser.add_argument("--chunk", type=int, default=65536)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    codec = Codec(load_spec())
    hello, stream = build_stream(codec, args.frames)
    reader_best = max(
        link_rate(hello, stream, args.frames, args.chunk, take=False) for _ in range(args.repeats)
    )
    taken_best = max(
        link_rate(hello, stream, args.frames, args.chunk, take=True) for _ in range(args.repeats)
    )
    decoder_best = max(
        decoder_rate(codec, stream, args.frames, args.chunk) for _ in range(args.repeats)
    )
    print(
        json.dumps(
            {
                "frames": args.frames,
                "chunk_bytes": args.chunk,
                "link_reader_frames_per_s": round(reader_best),
                "link_reader_and_read_samples_frames_per_s": round(taken_best),
                "bare_stream_decoder_frames_per_s": round(decoder_best),
            }
        )
    )


if __name__ == "__main__":
    main()
