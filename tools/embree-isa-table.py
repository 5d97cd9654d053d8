#!/usr/bin/env python3
"""The table of tools/embree-isa.sh's output: each program's median over the rounds, per row,
and svoray's kernels against each Embree level (and against the scalar walk).

    tools/embree-isa.sh 3 > runs.txt; python3 tools/embree-isa-table.py runs.txt
"""
import collections
import statistics
import sys


def main(path):
    runs = collections.defaultdict(list)
    rows, programs = [], []
    try:
        lines = open(path).read().splitlines()
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    for line in lines:
        parts = line.split()
        if len(parts) != 4:
            continue
        try:
            ms = float(parts[3])
        except ValueError:
            continue
        row, program = parts[1], parts[2]
        runs[(row, program)].append(ms)
        if row not in rows:
            rows.append(row)
        if program not in programs:
            programs.append(program)
    if not rows:
        sys.exit(f"{path}: no lines of the form 'round row program ms'")
    kernels = [p for p in programs if p.startswith("svoray-")]
    embrees = [p for p in programs if p.startswith("embree-")]
    ratios = [(k, e) for k in kernels for e in embrees] + [(k, "svoray-off") for k in kernels if k != "svoray-off"]
    head = ["row"] + programs + [f"{k[7:]} / {e.split('-', 1)[1]}" for k, e in ratios]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        median = {p: statistics.median(runs[(row, p)]) for p in programs if runs.get((row, p))}
        cells = [row] + [f"{median[p]:.1f}" if p in median else "—" for p in programs]
        for k, e in ratios:
            cells.append(f"{median[k] / median[e]:.2f}x" if k in median and e in median else "—")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
