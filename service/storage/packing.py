"""Compact storage of JSON documents: orjson text compressed with zlib, in a binary column.

Why: a stored Beijing answer is ~320 kB of JSON (times as floats, ISO strings, compositions) and its request
~75 kB, about 150 MB a day per network at one decision per 4 min. zlib at level 1 shrinks both about 4.7x
for a few ms per decision, on the request path (persist); level 6 gains little more for 3-4x the time.
Chosen over storing only the integers and recomputing the schedule on read: a read would then need the
network and an LP solve, and the stored answer would no longer be byte for byte what was served.
"""

from __future__ import annotations

import zlib

import orjson

LEVEL = 1  # 4.7x smaller in ~6 ms for a Beijing answer; level 6 is 5.8x in ~22 ms (bench/storage.py)


def pack(document: dict) -> bytes:
    """``document`` as compressed JSON bytes."""
    return zlib.compress(orjson.dumps(document), LEVEL)


def unpack(data: bytes) -> dict:
    return orjson.loads(zlib.decompress(data))
