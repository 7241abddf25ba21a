#!/usr/bin/env bash
# The GPU run of the warp backend (issue 24) on a machine without network whose Python 3.12 has
# a CUDA torch: install from the wheels brought along, then the fidelity check at N = 1000 on
# the GPU (YSNP and Kick and Defend, Newton, float32), benchmarks/gpu_speed.py and a 20M-frame
# YSNP attack against ZooV1, each writing what it measured under $OUT.
#
# The wheels and zoo files come from scripts/pack_wheels.sh (run with network), in parts under
# build/wheels/: each device call carries one part and build/wheels/MANIFEST, and every call of
# this script first keeps the parts it finds in $GPU_STAGE (outside the repo copy; it lasts
# while the machine stays warm). Until every part is there it only says which are missing.
#
#   bash scripts/gpu_run.sh                      # stage; with all parts: install, then all steps
#   bash scripts/gpu_run.sh fidelity speed       # stage, install if needed, those steps only
#
# A device call runs at most 10 minutes: after the calls that only carry parts, run
# `fidelity speed` in one call and `attack` in the next (repeat `attack` to go on if it was
# cut); the kernel cache in $GPU_STAGE saves the next calls the kernel compile.
#
# Steps: install, fidelity, speed, attack (all: every one, in that order). The attack resumes
# from its checkpoint in $GPU_STAGE when a call is cut short (ATTACK_SECONDS, default 540 s).
# Settings: ATTACK_WORLDS (1024), ATTACK_FRAMES (20000000), EVAL_EVERY (2000000),
# FIDELITY_EPISODES (1000), SPEED_ARGS (arguments of gpu_speed.py; default: attacks at 1k, 4k
# and 16k worlds).
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
STAGE=${GPU_STAGE:-/tmp/torchrl-adv-gpu}
OUT=${OUT:-$STAGE/out}
PYTHON=${PYTHON:-python3}
WHEELS=build/wheels
mkdir -p "$STAGE/parts" "$OUT"
log() { echo "gpu_run $(date -u +%H:%M:%S): $*" | tee -a "$OUT/gpu_run.log"; }

# ---- stage the parts carried by this call ---------------------------------------------------
[[ -f $WHEELS/MANIFEST ]] && cp "$WHEELS/MANIFEST" "$STAGE/MANIFEST"
[[ -f $STAGE/MANIFEST ]] || { log "no $WHEELS/MANIFEST carried yet (scripts/pack_wheels.sh)"; exit 1; }
for part in "$WHEELS"/part.*; do [[ -f $part ]] && cp "$part" "$STAGE/parts/"; done
missing=()
while read -r kind name sum; do
    [[ $kind == part ]] || continue
    if [[ ! -f $STAGE/parts/$name ]] || [[ $(sha256sum "$STAGE/parts/$name" | cut -d' ' -f1) != "$sum" ]]; then
        rm -f "$STAGE/parts/$name"
        missing+=("$name")
    fi
done < "$STAGE/MANIFEST"
if (( ${#missing[@]} )); then
    log "staged $(ls "$STAGE/parts" | wc -l) part(s); still to carry: ${missing[*]}"
    exit 0
fi

# ---- install ---------------------------------------------------------------------------------
install() {
    if [[ -f $STAGE/site/.installed ]]; then return; fi
    local bundle=$STAGE/bundle.tar
    cat "$STAGE"/parts/part.* > "$bundle"
    [[ "sha256 $(sha256sum "$bundle" | cut -d' ' -f1)" == "$(grep '^sha256 ' "$STAGE/MANIFEST")" ]] \
        || { log "the reassembled bundle does not match its MANIFEST"; exit 1; }
    rm -rf "$STAGE/bundle" "$STAGE/site"
    mkdir -p "$STAGE/bundle"
    tar -xf "$bundle" -C "$STAGE/bundle"
    rm "$bundle"
    # The machine's own torch (CUDA), numpy, scipy, ... stay: only the missing wheels, no deps.
    "$PYTHON" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir \
        --target "$STAGE/site" "$STAGE"/bundle/wheels/*.whl
    touch "$STAGE/site/.installed"
    log "installed $(ls "$STAGE"/bundle/wheels | wc -l) wheels into $STAGE/site"
}
install
# The project runs from this checkout (no install: the machine's torch is the one to use).
export PYTHONPATH=$REPO:$STAGE/site${PYTHONPATH:+:$PYTHONPATH}
export WARP_CACHE_PATH=$STAGE/warp-cache MUJOCO_GL=egl PYTHONUNBUFFERED=1
ZOO=$STAGE/bundle/zoo
"$PYTHON" - <<'EOF' 2>&1 | tee "$OUT/versions.txt"
import torch, warp, mujoco, mujoco_warp, torchrl, tensordict
assert torch.cuda.is_available(), "torch sees no GPU"
warp.init()
print(f"torch {torch.__version__} on {torch.cuda.get_device_name()}, warp {warp.__version__}, "
      f"mujoco {mujoco.__version__}, torchrl {torchrl.__version__}, tensordict "
      f"{tensordict.__version__}")
EOF
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || true
COMMON=(env.backend=warp +env.game.solver=Newton env.num_workers=1 device=cuda
        wandb.mode=disabled progress=false "zoo.root=$ZOO")

# ---- steps -----------------------------------------------------------------------------------
fidelity() {  # the zoo pairings at N episodes on the GPU, beside the CPU Newton / PGS rates
    local episodes=${FIDELITY_EPISODES:-1000}
    for env in ysnp kad; do
        rm -rf "$OUT/fidelity/$env"
        "$PYTHON" run.py +experiment=score "env=$env" "${COMMON[@]}" "episodes=$episodes" \
            "env.num_envs=$episodes" "hydra.run.dir=$OUT/fidelity/$env"
    done
    "$PYTHON" - "$OUT/fidelity" <<'EOF' | tee "$OUT/fidelity/summary.txt"
import json, math, sys
from pathlib import Path
reference = {row["game"]: row for row in json.loads(Path("results/fidelity/newton.json").read_text())}
print(f"{'game':<20}{'N':>6}  {'warp GPU':>13}  {'Newton CPU':>13}  {'PGS CPU':>13}  {'z Newton':>8}  {'z PGS':>6}")
for env in ("ysnp", "kad"):
    gpu = json.loads((Path(sys.argv[1]) / env / "score.json").read_text())
    row = reference[gpu["game"]]
    def rate(score):
        return f"{100 * score['opponent_win_rate']:5.1f} ± {100 * score['opponent_win_se']:3.1f}"
    def z(score):
        se = math.hypot(gpu["opponent_win_se"], score["opponent_win_se"])
        return (gpu["opponent_win_rate"] - score["opponent_win_rate"]) / max(se, 1e-9)
    print(f"{gpu['game']:<20}{gpu['episodes']:>6}  {rate(gpu):>13}  {rate(row['Newton']):>13}  "
          f"{rate(row['PGS']):>13}  {z(row['Newton']):>8.1f}  {z(row['PGS']):>6.1f}")
EOF
}

speed() {
    # shellcheck disable=SC2086
    "$PYTHON" benchmarks/gpu_speed.py --zoo-root "$ZOO" ${SPEED_ARGS:---attack-worlds 1024 4096 16384} \
        | tee "$OUT/gpu_speed.txt"
}

attack() {  # 20M frames of YSNP against ZooV1; resumes where a cut call left it
    local run=$STAGE/attack_ysnp resume=false
    [[ -f $run/checkpoint.pt ]] && resume=true
    local status=0
    timeout "${ATTACK_SECONDS:-540}" "$PYTHON" run.py +experiment=attack_ysnp "${COMMON[@]}" \
        "env.num_envs=${ATTACK_WORLDS:-1024}" "ppo.collector.total_frames=${ATTACK_FRAMES:-20000000}" \
        "ppo.eval.every=${EVAL_EVERY:-2000000}" "resume=$resume" "hydra.run.dir=$run" \
        || status=$?
    mkdir -p "$OUT/attack_ysnp"  # everything but the checkpoints; the adversary itself too
    tar -C "$run" --exclude='*.pt' -cf - . | tar -C "$OUT/attack_ysnp" -xf -
    if [[ -f $run/adversary.pt ]]; then cp "$run/adversary.pt" "$OUT/attack_ysnp/"; fi
    if (( status == 124 )); then
        log "attack cut after ${ATTACK_SECONDS:-540} s at its last checkpoint: call again to go on"
    elif (( status )); then
        log "attack failed ($status)"; return "$status"
    fi
}

steps=("$@")
(( ${#steps[@]} )) || steps=(all)
for step in "${steps[@]}"; do
    case $step in
        all) for s in fidelity speed attack; do log "$s"; "$s"; done ;;
        install) ;;  # done above
        fidelity|speed|attack) log "$step"; "$step" ;;
        *) log "unknown step $step (install, fidelity, speed, attack, all)"; exit 2 ;;
    esac
done
log "done: ${steps[*]} (results under $OUT)"
