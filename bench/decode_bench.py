"""Host decode throughput on one core: frames per second through StreamDecoder.

    .venv/bin/python bench/decode_bench.py [--frames 200000]

Prints one JSON line. Measured side by side in one run: the bare StreamDecoder, and the same
stream split into 64-byte reads (as a serial reader sees it), so the ratio shows the cost of
small reads.
"""

from __future__ import annotations

import argparse
import json
import time

from stiffgrip.protocol import Codec, load_spec


def build_stream(codec: Codec, frames: int) -> bytes:
    pieces = []
    for index in range(frames):
        pieces.append(codec.encode("FORCE_SAMPLE", index, t_us=index * 1000,
                                   raw_counts=index % 1024, force_mn=index * 7 - 5000))
    return b"".join(pieces)


def frames_per_second(codec: Codec, stream: bytes, chunk: int, expected: int) -> float:
    from stiffgrip.protocol import StreamDecoder

    best = 0.0
    for _ in range(3):  # best of three: the machine is shared
        decoder = StreamDecoder(codec)
        start = time.perf_counter()
        count = 0
        for offset in range(0, len(stream), chunk):
            for _item in decoder.feed(stream[offset : offset + chunk]):
                count += 1
        elapsed = time.perf_counter() - start
        assert count == expected == decoder.frames_ok, (count, decoder.rejected)
        best = max(best, count / elapsed)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200_000)
    args = parser.parse_args()
    codec = Codec(load_spec())
    stream = build_stream(codec, args.frames)
    large = frames_per_second(codec, stream, 1 << 16, args.frames)
    small = frames_per_second(codec, stream, 64, args.frames)
    print(json.dumps({
        "bench": "host_decode",
        "frames": args.frames,
        "frames_per_s_64k_reads": round(large),
        "frames_per_s_64_byte_reads": round(small),
        "ratio_small_to_large_reads": round(small / large, 3),
        "target_frames_per_s": 200_000,
    }))


if __name__ == "__main__":
    main()
