#!/usr/bin/env bash
# Pack, on a machine with the package index, what scripts/gpu_run.sh installs on a GPU machine
# without network (Python 3.12, CUDA torch preinstalled with numpy, scipy, pandas, matplotlib,
# scikit-learn, lxml, absl-py, etils, PyYAML, tqdm, cloudpickle, protobuf, requests, ...):
# the cp312 manylinux wheels of the packages it lacks (versions from constraints.txt) and the
# zoo files of YSNP and Kick and Defend (ZooV1 / ZooO1), as one tar split into parts that each
# fit one device call beside the working tree.
#
#   bash scripts/pack_wheels.sh            # -> build/wheels/part.00 ... and MANIFEST
#   PART_SIZE=40 bash scripts/pack_wheels.sh   # parts of 40 MiB instead of the computed size
#
# The working tree, the carried paths and shared/ travel together within 64 MiB a call: the
# part size is 64 MiB less what the working tree weighs now (tracked and untracked files that
# git does not ignore) less a margin of 4 MiB. Each call carries one part and the MANIFEST
# (see scripts/gpu_run.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
ZOO=${ZOO_ROOT:-../shared/agent-zoo}
DEST=build/wheels
# What the GPU image lacks: MuJoCo and dm_control, MuJoCo Warp, TorchRL, Hydra, and their
# own needs not in the image (hoptorch, pyvers, orjson, ...).
LACKING=(mujoco mujoco-core mujoco-studio mujoco-studio-wasm websockets glfw PyOpenGL
         dm_control dm-env dm-tree labmaze mujoco-warp warp-lang torchrl tensordict hoptorch
         pyvers orjson importlib_metadata lazy-importer hydra-core omegaconf)
PURE_SDIST=(antlr4-python3-runtime)  # published as a source archive only: built here
ZOO_FILES=(you-shall-not-pass/agent1_parameters-v1pkl you-shall-not-pass/agent2_parameters-v1.pkl
           kick-and-defend/kicker/agent1_parameters-v1.pkl
           kick-and-defend/defender/agent2_parameters-v1.pkl)

pinned() {  # the exact version of a package in constraints.txt (names compared as pip does)
    local want
    want=$(echo "$1" | tr 'A-Z_.' 'a-z--')
    while IFS= read -r line; do
        [[ $line == \#* || -z $line ]] && continue
        if [[ $(echo "${line%%==*}" | tr 'A-Z_.' 'a-z--') == "$want" ]]; then
            echo "$line"; return 0
        fi
    done < constraints.txt
    echo "pack_wheels: $1 is not in constraints.txt" >&2; return 1
}

stage=$(mktemp -d)
trap 'rm -rf "$stage"' EXIT
mkdir -p "$stage/wheels" "$stage/zoo"
requirements=()
for name in "${LACKING[@]}"; do requirements+=("$(pinned "$name")"); done
"$PYTHON" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
    --platform manylinux_2_24_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux_2_5_x86_64 \
    --platform manylinux1_x86_64 -d "$stage/wheels" "${requirements[@]}"
for name in "${PURE_SDIST[@]}"; do
    "$PYTHON" -m pip wheel -q --no-deps -w "$stage/wheels" "$(pinned "$name")"
done
count=$(ls "$stage/wheels" | wc -l)
expected=$(( ${#LACKING[@]} + ${#PURE_SDIST[@]} ))
[[ $count -eq $expected ]] || { echo "pack_wheels: $count wheels, expected $expected" >&2; exit 1; }
for file in "${ZOO_FILES[@]}"; do
    mkdir -p "$stage/zoo/$(dirname "$file")"
    cp "$ZOO/$file" "$stage/zoo/$file"
done
tar -cf "$stage/bundle.tar" -C "$stage" wheels zoo

if [[ -z ${PART_SIZE:-} ]]; then
    tree_bytes=$( (git ls-files -z; git ls-files -z --others --exclude-standard) \
                  | xargs -0 -r stat -c %s 2>/dev/null | awk '{s += $1} END {print s + 0}')
    PART_SIZE=$(( 64 - tree_bytes / 1048576 - 1 - 4 ))
fi
(( PART_SIZE >= 8 )) || { echo "pack_wheels: the working tree leaves no room for parts" >&2; exit 1; }
rm -rf "$DEST"
mkdir -p "$DEST"
split -b "${PART_SIZE}M" -d "$stage/bundle.tar" "$DEST/part."
{
    echo "sha256 $(sha256sum "$stage/bundle.tar" | cut -d' ' -f1)"
    for part in "$DEST"/part.*; do echo "part $(basename "$part") $(sha256sum "$part" | cut -d' ' -f1)"; done
} > "$DEST/MANIFEST"
echo "pack_wheels: $count wheels and ${#ZOO_FILES[@]} zoo files," \
     "$(du -m "$stage/bundle.tar" | cut -f1) MiB in $(ls "$DEST"/part.* | wc -l) parts of" \
     "${PART_SIZE} MiB under $DEST (carry one part and $DEST/MANIFEST per call)"
