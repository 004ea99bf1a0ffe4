#!/usr/bin/env bash
# Rebuild benchmarks/navol-real-v1 from the four AWS RoboMaker Gazebo worlds (MIT-0) at their
# pinned commits, and compare the result with the shipped manifest.
#
#   bash benchmarks/build_real_v1.sh WORK_DIR [OUT_DIR]
#
# WORK_DIR/<name> is used as the world's checkout if it exists (a clone or an extracted tree at the
# pinned commit), else the repository is cloned there (network). OUT_DIR defaults to
# WORK_DIR/navol-real-v1; its manifest is then compared with benchmarks/navol-real-v1/manifest.json
# (scene content hashes and episodes). Run from the repository root. One process, one thread.
set -euo pipefail

WORK=${1:?usage: bash benchmarks/build_real_v1.sh WORK_DIR [OUT_DIR]}
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)
OUT=${2:-$WORK/navol-real-v1}
abspath() { echo "$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"; }  # keeps venv symlinks
NAVOL=$(abspath "${NAVOL:-.venv/bin/navol}")
PY=$(abspath "${PY:-.venv/bin/python}")
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

# scene name | repository (github.com/aws-robotics/...) | commit | world file | extra import flags
WORLDS=(
  "small-house|aws-robomaker-small-house-world|dd44be6205b2e6577bf641300dacc1699cb2ca81|worlds/small_house.world|"
  "bookstore|aws-robomaker-bookstore-world|ed542eb41809d5c5f1c67f32d4ba24e0e90886b3|worlds/bookstore.world|"
  "small-warehouse|aws-robomaker-small-warehouse-world|3c23a698bf0b4e366ddf8b084af507c519bd3483|worlds/small_warehouse.world|"
  "hospital|aws-robomaker-hospital-world|39969a9d250135835cf13b480865647d1a87b6f4|worlds/hospital.world|--sdf.missing-models warn"
)
# Files that the snapshot the shipped scenes were imported from did not hold (large blobs left out
# of it); they are removed here so that a full clone imports to the same scenes. All but one are
# textures (colour only); the bookstore's BookshelfA visual mesh falls back to its collision boxes.
ABSENT=(
  "small-house|models/aws_robomaker_residential_Carpet_01/materials/textures/aws_Carpet_01.png"
  "small-house|models/aws_robomaker_residential_DeskPortraitB_02/materials/textures/DeskPortraitB_02.jpg"
  "small-house|models/aws_robomaker_residential_DeskPortraitC_01/materials/textures/DeskPortraitC_01.jpg"
  "small-house|photos/DeskPortraitB_02.jpg"
  "small-house|photos/DeskPortraitC_01.jpg"
  "bookstore|models/aws_robomaker_retail_BookshelfA_01/meshes/aws_BookshelfA_01_visual.DAE"
  "bookstore|models/aws_robomaker_retail_Horologe_01/materials/textures/aws_Horologe_01.png"
  "hospital|models/aws_robomaker_hospital_floor_01_floor/meshes/aws_robomaker_hospital_floor_01_floor.png"
  "hospital|models/aws_robomaker_hospital_floor_02_floor/meshes/aws_robomaker_hospital_floor_02_floor.png"
  "hospital|models/aws_robomaker_residential_Carpet_01/materials/textures/aws_Carpet_01.png"
)

mkdir -p "$WORK/scenes"
SCENES=()
for row in "${WORLDS[@]}"; do
  IFS='|' read -r name repo commit world flags <<<"$row"
  dir="$WORK/$name"
  if [ ! -d "$dir" ]; then
    git clone -q "https://github.com/aws-robotics/$repo.git" "$dir"
    git -C "$dir" checkout -q "$commit"
  fi
  if [ -d "$dir/.git" ] && [ "$(git -C "$dir" rev-parse HEAD)" != "$commit" ]; then
    echo "error: $dir is at $(git -C "$dir" rev-parse HEAD), the benchmark pins $commit" >&2
    exit 1
  fi
  for a in "${ABSENT[@]}"; do
    [ "${a%%|*}" = "$name" ] && rm -f "$dir/${a#*|}"
  done
  # imported from inside the checkout: the scene records its source path relative to it, so the
  # content hash does not depend on where WORK_DIR is
  # shellcheck disable=SC2086  # flags is a word list
  (cd "$dir" && "$NAVOL" -q scenes import "$world" --models models --sdf.env-paths false \
    --sdf.progress false $flags --out "$WORK/scenes/$name.npz")
  SCENES+=("$WORK/scenes/$name.npz")
done

# Agent, camera, cap and difficulty bins as benchmarks/navol-procedural-v1 (the build defaults).
"$NAVOL" bench build --name navol-real-v1 --version 1 --seed 1000000 --episodes 40 \
  --out "$OUT" --scenes "${SCENES[@]}"

"$PY" - "$OUT/manifest.json" benchmarks/navol-real-v1/manifest.json <<'EOF'
import json, sys
new, old = (json.load(open(p)) for p in sys.argv[1:3])
keys = ("name", "content_hash", "episodes_hash")
a = [tuple(s[k] for k in keys) for s in new["scenes"]]
b = [tuple(s[k] for k in keys) for s in old["scenes"]]
if a == b and new["episodes"] == old["episodes"]:
    print(f"{sys.argv[1]}: same scenes and episodes as {sys.argv[2]}")
else:
    for x, y in zip(a, b):
        print(("same     " if x == y else "DIFFERENT"), x[0], "rebuilt", x[1][:12], x[2][:12], "shipped", y[1][:12], y[2][:12])
    sys.exit(f"{sys.argv[1]} differs from {sys.argv[2]}")
EOF
