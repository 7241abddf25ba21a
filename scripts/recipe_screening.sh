#!/bin/bash
# Issue #39's screening: every attack recipe against the game's best so far (the control), three
# seeds each, in one folder per game, so that attack_report compares them seeds against seeds.
#   GAME=ysnp|kad   (default ysnp; victim ZooV1)
#   FRAMES=2000000  (first pass; FRAMES=5000000 later continues every run from its checkpoint)
#   SEEDS=0,1,2     VARIANTS="control original ..." (default: all of the game's)
#   DRY=1           print the commands only
#   OUT=results/runs  NUM_ENVS=128  EXTRA="..." (more overrides: a quick check of the script)
#   RUN=/frozen/checkout/run.py  PROJECT=.   the code of a frozen checkout (git worktree), so that
#                   edits here do not reach the runs; their files still land in PROJECT
# Every run resumes (the seeds sweep sets resume=true), so the script can be stopped and rerun.
# At the end the screening table (attack_screening.md, each variant's difference to the control
# in standard errors) is written into the folder: attack_report --control.
set -e
cd "${PROJECT:-$(dirname "$0")/..}"
GAME=${GAME:-ysnp}
FRAMES=${FRAMES:-2000000}
SEEDS=${SEEDS:-0,1,2}
OUT=${OUT:-results/runs}
NUM_ENVS=${NUM_ENVS:-128}
PY="${PYTHON:-python} ${RUN:-run.py}"
case $GAME in
  ysnp)  EXP=attack_ysnp; CONTROL="attack.shaping=victim_value"; CONTROL_NAME=victim_value
         ALL="control original original_step novelty mixture anneal_lr init_std" ;;
  kad)   EXP=attack_kad;  CONTROL="attack.shaping=null"; CONTROL_NAME=plain
         # no mixture: Kick and Defend has no fine-tuned victims (defend_kad makes them)
         ALL="control original original_step novelty anneal_lr init_std" ;;
  *) echo "GAME must be ysnp or kad, not '$GAME'" >&2; exit 2 ;;
esac
recipe() {  # a variant's overrides: one change to the control (original: the paper's own recipe)
  case $1 in
    control)   echo "$CONTROL" ;;
    original)  echo "attack.shaping=null attack.reward=gym_compete ppo.loss.reward_norm=return_std ppo.model.obs_clip=10" ;;
    # and its observation normaliser learning at every step, as VecNormalize's
    original_step) echo "$(recipe original) ppo.model.obs_norm_update=step" ;;
    novelty)   if [ "$CONTROL" = attack.shaping=null ]; then echo "attack.shaping=victim_novelty"
               else echo "attack.shaping=[${CONTROL#attack.shaping=},victim_novelty]"; fi ;;
    # victim_value shaping cannot go with a mixture (whose value would it be?): on plain PPO
    mixture)   echo "attack.shaping=null attack.victim_mixture=[ZooSV1,ZooDV1]" ;;
    # one schedule over the screen's 5M, whatever the pass (FRAMES) stops at
    anneal_lr) echo "$CONTROL ppo.optim.anneal_lr=true ppo.optim.anneal_frames=5000000" ;;
    # actions' std 0.2 at first, half the humanoids' +-0.4 clip, instead of stable-baselines' 1
    init_std)  echo "$CONTROL ppo.model.init_std=0.2" ;;
    *) echo "unknown variant '$1' (valid: $ALL)" >&2; exit 2 ;;
  esac
}
for variant in ${VARIANTS:-$ALL}; do
  overrides=$(recipe "$variant")
  cmd="$PY -m +experiment=$EXP +sweep=seeds $overrides env.num_envs=$NUM_ENVS seed=$SEEDS \
ppo.collector.total_frames=$FRAMES progress=false hydra.sweep.dir=$OUT/screen_${GAME}_ZooV1 $EXTRA"
  date; echo "== $GAME $variant: $cmd"
  [ -n "$DRY" ] || $cmd
done
[ -n "$DRY" ] || ${PYTHON:-python} -m torchrl_adv.pipelines.reports.attack_report \
  "$OUT/screen_${GAME}_ZooV1" --control $CONTROL_NAME
date; echo SCREENING DONE
