#!/usr/bin/env python3
"""Turns an image from ../shared/peers' Embree baseline (binary PPM, background (40,40,50)) into
the run-length hit mask that svo-cpu's baseline test reads.

    python3 tools/ppm_to_mask_rle.py /tmp/monu1.ppm > crates/svo-cpu/tests/data/monu1.mask.rle

Format: a line "svoray-mask-rle 1", a line "W H", then the lengths of alternating runs of miss
and hit pixels (starting with misses, row 0 at the top), space-separated on one line.
"""
import sys

data = open(sys.argv[1], "rb").read()
magic, dims, maxval, pixels = data.split(b"\n", 3)
assert magic == b"P6" and maxval == b"255", "expected a binary 8-bit PPM"
w, h = map(int, dims.split())
background = bytes([40, 40, 50])
runs, current, length = [], False, 0
for i in range(w * h):
    hit = pixels[3 * i : 3 * i + 3] != background
    if hit == current:
        length += 1
    else:
        runs.append(length)
        current, length = hit, 1
runs.append(length)
print("svoray-mask-rle 1")
print(w, h)
print(" ".join(map(str, runs)))
