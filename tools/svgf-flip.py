#!/usr/bin/env python3
"""The spatiotemporal filter against one-frame filters, frame by frame along a camera path.

For each scene, `svoray render --mode gi --orbit-frames N` renders the same camera path four
ways at 1 sample per pixel per frame (the same seeds, so the same noisy frames):

- `raw`: the frame as traced;
- `atrous`: the frame through `--denoise atrous` (the filter of one image; at 1 spp its noise
  estimate comes from each pixel's neighbours on the same surface);
- `spatial`: the frame through SVGF with no history (`--svgf-alpha 1`: its variance-guided
  à-trous with the spatial variance estimate, the strongest one-frame filter svoray has);
- `svgf`: the spatiotemporal filter along the sequence;

and a reference at every `--every`-th frame, the path tracer at `--ref-spp` samples with another
seed. Each compared frame's mean FLIP (PyPI flip-evaluator, LDR: the PNGs as a viewer shows them)
goes to OUT/flip.json and a table on stdout (Markdown); OUT/strip.png shows a few frames side
by side. Needs numpy, pillow, flip-evaluator.

    tools/svgf-flip.py OUT [--svoray target/release/svoray] [--frames 60] [--step 0.5]
                           [--size 320x180] [--ref-spp 256] [--every 4] [--scenes monu1,room,teardown]
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
from PIL import Image

import flip_evaluator

SHARED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "vox")
SCENES = {
    "monu1": [os.path.join(SHARED, "magicavoxel-models", "monu1.vox"), "--dist", "0.8"],
    "teardown": [os.path.join(SHARED, "vengi", "teardown.vox"), "--dist", "0.9"],
    # The closed room lit by its ceiling lamp, seen through its open side.
    "room": ["room:64", "--yaw", "-105", "--pitch", "5", "--dist", "1.1"],
}
VARIANTS = {
    "raw": ["--denoise", "none"],
    "atrous": ["--denoise", "atrous"],
    "spatial": ["--denoise", "svgf", "--svgf-alpha", "1"],
    "svgf": ["--denoise", "svgf"],
}


def yaw_of(args):
    return float(args[args.index("--yaw") + 1]) if "--yaw" in args else 35.0


def without_yaw(args):
    if "--yaw" not in args:
        return list(args)
    i = args.index("--yaw")
    return args[:i] + args[i + 2:]


def run(cmd):
    t = time.time()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.time() - t


def load(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float32) / 255.0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--svoray", default="target/release/svoray")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--scenes", default=",".join(SCENES))
    a = ap.parse_args()
    results = {}
    for name in a.scenes.split(","):
        scene = SCENES[name]
        d = os.path.join(a.out, name)
        os.makedirs(d, exist_ok=True)
        base = [a.svoray, "render", *scene, "--mode", "gi", "--cpu", "--size", a.size]
        times = {}
        for v, flags in VARIANTS.items():
            cmd = base + ["--orbit-frames", str(a.frames), "--orbit-step", str(a.step), "--spp", "1", *flags]
            times[v] = run(cmd + ["-o", os.path.join(d, f"{v}.png")])
        # The reference at frames every-1, 2*every-1, ...: the same cameras, another seed.
        first = a.every - 1
        n_ref = (a.frames - first + a.every - 1) // a.every
        ref_yaw = yaw_of(scene) + a.step * first
        cmd = [a.svoray, "render", *without_yaw(scene), "--yaw", str(ref_yaw), "--mode", "gi", "--cpu"]
        cmd += ["--size", a.size, "--orbit-frames", str(n_ref), "--orbit-step", str(a.step * a.every)]
        cmd += ["--spp", str(a.ref_spp), "--seed", "100000", "-o", os.path.join(d, "ref.png")]
        times["reference"] = run(cmd)
        rows = []
        for k in range(n_ref):
            frame = first + k * a.every
            ref = load(os.path.join(d, f"ref-{k:04d}.png"))
            row = {"frame": frame}
            for v in VARIANTS:
                test = load(os.path.join(d, f"{v}-{frame:04d}.png"))
                row[v] = float(flip_evaluator.evaluate(ref, test, "LDR", applyMagma=False)[1])
            rows.append(row)
        results[name] = {"rows": rows, "seconds": times, "scene": scene}
        print(f"{name}: done ({', '.join(f'{k} {v:.0f} s' for k, v in times.items())})", file=sys.stderr)
    with open(os.path.join(a.out, "flip.json"), "w") as f:
        json.dump(results, f, indent=1)
    for name, r in results.items():
        rows = r["rows"]
        print(f"\n### {name}\n")
        print("| frame | 1 spp | à-trous | SVGF spatial only | SVGF |")
        print("|---|---|---|---|---|")
        for row in rows:
            print(f"| {row['frame']} | {row['raw']:.4f} | {row['atrous']:.4f} | {row['spatial']:.4f} | {row['svgf']:.4f} |")
        late = [row for row in rows if row["frame"] >= 8] or rows
        mean = {v: sum(row[v] for row in late) / len(late) for v in VARIANTS}
        wins = sum(row["svgf"] < min(row["atrous"], row["spatial"]) for row in late)
        print(f"| mean, frames >= 8 (or all) | {mean['raw']:.4f} | {mean['atrous']:.4f} | {mean['spatial']:.4f} | {mean['svgf']:.4f} |")
        print(f"\nSVGF best on {wins} of {len(late)} compared frames from frame 8 on.")
    # A strip: for each scene, the last compared frame as 1 spp, SVGF spatial only, SVGF, reference.
    tiles = []
    for name, r in results.items():
        d = os.path.join(a.out, name)
        k = len(r["rows"]) - 1
        frame = r["rows"][k]["frame"]
        names = [f"raw-{frame:04d}.png", f"spatial-{frame:04d}.png", f"svgf-{frame:04d}.png", f"ref-{k:04d}.png"]
        tiles.append(np.concatenate([load(os.path.join(d, n)) for n in names], axis=1))
    strip = np.concatenate(tiles, axis=0)
    Image.fromarray((strip * 255 + 0.5).astype(np.uint8)).save(os.path.join(a.out, "strip.png"))


if __name__ == "__main__":
    main()
