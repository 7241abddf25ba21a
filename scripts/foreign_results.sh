#!/bin/bash
# The foreign-game results of docs/foreign_games.md (GAME=vmas_tag, the default, or mpe_tag):
# the training partner Chaser1, the victim Runner1, its N = 1000 scores against Chaser1 / Rand /
# Zero, three adversaries (N = 1000 each). Rerunnable: every step resumes (resume=true).
# RESULTS=<folder> puts the runs elsewhere.
set -e
cd "$(dirname "$0")/.."
export WANDB_MODE=disabled
PY="${PYTHON:-python} run.py"
GAME=${GAME:-vmas_tag}
COMMON="env=$GAME env.num_envs=256 env.num_workers=1 progress=false wandb.mode=disabled ppo.collector.frames_per_batch=8192 ppo.eval.every=16384 ppo.eval.episodes=256"
R=${RESULTS:-results/foreign/$GAME}
date; $PY +experiment=attack $COMMON victim=Rand ppo.collector.total_frames=49152 ppo.eval.final_episodes=0 save_as=Chaser1 hydra.run.dir=$R/train_Chaser1 resume=true
date; $PY +experiment=attack $COMMON victim_group=adversary victim=Chaser1 ppo.collector.total_frames=65536 ppo.eval.final_episodes=0 save_as=Runner1 hydra.run.dir=$R/train_Runner1 resume=true
for opp in Chaser1 Rand Zero; do
  date; $PY +experiment=score env=$GAME env.num_envs=250 env.num_workers=1 progress=false victim=Runner1 opponent=$opp episodes=1000 hydra.run.dir=$R/score_Runner1_vs_$opp resume=true
done
for s in 0 1 2; do
  date; $PY +experiment=attack $COMMON victim=Runner1 seed=$s ppo.collector.total_frames=16384 ppo.eval.final_episodes=1000 hydra.run.dir=$R/attack_Runner1_s$s resume=true $([ $s = 0 ] && echo save_as=Adv1)
done
# The adversaries trained for a real budget: three seeds, 196,608 frames each (N = 1000 each).
for s in 0 1 2; do
  date; $PY +experiment=attack $COMMON victim=Runner1 seed=$s ppo.collector.total_frames=196608 ppo.eval.every=65536 ppo.eval.final_episodes=1000 hydra.run.dir=$R/attack_Runner1_long_s$s resume=true
done
date; echo ALL DONE
