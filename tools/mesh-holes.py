#!/usr/bin/env python3
"""Holes and extra pixels of a voxelized mesh against Embree tracing the mesh's own triangles.

    tools/mesh-holes.py EMBREE.ppm SVORAY.png [--band PX]

A miss is the peers' background (40, 40, 50), or black in svoray's `--mode mask`.
A hole is a pixel Embree's triangles hit that the voxels miss; an extra is a pixel the voxels
hit that the triangles miss, counted as outside the band when no triangle hit lies within
PX pixels of it (default 2)."""
import sys
import numpy as np
from PIL import Image

args = sys.argv[1:]
band = 2
if "--band" in args:
    i = args.index("--band")
    band = int(args[i + 1])
    del args[i:i + 2]
ref = np.asarray(Image.open(args[0]).convert("RGB")).astype(int)
test = np.asarray(Image.open(args[1]).convert("RGB")).astype(int)
assert ref.shape == test.shape, (ref.shape, test.shape)
bg = np.array([40, 40, 50])
hit_r = np.any(ref != bg, axis=2)
hit_t = np.any(test != bg, axis=2) & np.any(test != 0, axis=2)  # --mode mask: black
holes = hit_r & ~hit_t
extra = hit_t & ~hit_r
near = np.zeros_like(hit_r)
for dy in range(-band, band + 1):
    for dx in range(-band, band + 1):
        near |= np.roll(np.roll(hit_r, dy, 0), dx, 1)
outside = extra & ~near
print(f"triangle hits {hit_r.sum()}, voxel hits {hit_t.sum()}, holes {holes.sum()}, "
      f"extra {extra.sum()} ({extra.sum() / max(1, hit_r.sum()) * 100:.2f}%), extra beyond {band} px {outside.sum()}")
