#!/usr/bin/env bash
# Renders every mode on the CPU and on the GPU (any adapter, lavapipe included) for three scenes
# into DIR, as PNG and EXR, and prints their checksums: run before and after a refactor, then
# `diff` the two listings (every image should be byte-identical).
#   tools/snapshot-images.sh /tmp/before [path/to/svoray]
set -euo pipefail
dir=${1:?usage: snapshot-images.sh DIR [SVORAY]}
bin=${2:-target/release/svoray}
mkdir -p "$dir"
corpus=${SVORAY_VOX_CORPUS:-../shared/vox}
scenes=("terrain:128:7" "perlin:64:3")
if [ -f "$corpus/magicavoxel-models/monu9.vox" ]; then scenes+=("$corpus/magicavoxel-models/monu9.vox"); fi
for scene in "${scenes[@]}"; do
  name=$(basename "${scene//:/_}" .vox)
  for device in cpu gpu; do
    for mode in shaded primary normals depth albedo mask steps gi; do
      extra=()
      if [ "$mode" = gi ]; then extra=(--spp 4 --denoise atrous); fi
      for ext in png exr; do
        "$bin" render "$scene" --device "$device" --mode "$mode" --size 240x160 "${extra[@]}" \
          -o "$dir/$name-$device-$mode.$ext" >/dev/null
      done
    done
  done
done
(cd "$dir" && sha256sum -- *.png *.exr)
