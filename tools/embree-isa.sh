#!/usr/bin/env bash
# Primary rays per instruction set: svoray's AVX-512, AVX2 and scalar walks (SVORAY_SIMD) against
# Embree at its full ISA and capped at AVX2 (-isa avx2), alternating in every round, 1280x720,
# 2 threads, 10 frames after a warm-up. Prints one line per run: round row program ms;
# tools/embree-isa-table.py turns those lines into the table docs/PERFORMANCE.md shows.
#   tools/embree-isa.sh [ROUNDS] [SVORAY] [EMBREE]
# EMBREE defaults to /tmp/embree_voxbench, built as ../shared/peers/README.md says.
# Environment: THREADS (default 2) for both programs; EMBREE_ISAS (default "full avx2"), the
# Embree levels to run, e.g. "avx2 sse2 sse4.2" to set the scalar walk against Embree's SSE.
set -euo pipefail
rounds=${1:-3}
bin=${2:-target/release/svoray}
embree=${3:-/tmp/embree_voxbench}
threads=${THREADS:-2}
read -r -a isas <<< "${EMBREE_ISAS:-full avx2}"
vox=../shared/vox/magicavoxel-models
tmp=$(mktemp -d)
"$bin" convert perlin:256 "$tmp/perlin256.vox" >/dev/null
# The AVX-512 walk only where the CPU has it (SVORAY_SIMD names a kernel the CPU lacks: ignored).
kernels=(avx2 off)
if grep -qw avx512f /proc/cpuinfo; then kernels=(avx512 "${kernels[@]}"); fi
rows=("$vox/monu1.vox:1.6" "$vox/monu1.vox:0.7" "$vox/monu3.vox:0.9" "$vox/menger.vox:0.9" "$tmp/perlin256.vox:1.6" "terrain:512:0.8")
for r in $(seq "$rounds"); do
  for row in "${rows[@]}"; do
    scene=${row%:*}; dist=${row##*:}; name=$(basename "$scene")
    for simd in "${kernels[@]}"; do
      ms=$(SVORAY_SIMD=$simd "$bin" bench "$scene" --dist "$dist" --threads "$threads" --frames 10 --json 2>/dev/null | sed -E 's/.*"median_ms":([0-9.]+).*/\1/')
      echo "$r $name@$dist svoray-$simd $ms"
    done
    # terrain:N is svoray's generator; Embree's gen:terrain is another scene, so no Embree row.
    if [[ $scene == *.vox ]]; then
      for isa in "${isas[@]}"; do
        extra=(); [[ $isa != full ]] && extra=(-isa "$isa")
        ms=$("$embree" "$scene" -W 1280 -H 720 -threads "$threads" -frames 10 -geom quads -packet 16 -dist "$dist" "${extra[@]}" 2>&1 | sed -nE 's/.*frame avg ([0-9.]+) ms.*/\1/p')
        echo "$r $name@$dist embree-$isa $ms"
      done
    fi
  done
done
rm -rf "$tmp"
