#!/usr/bin/env bash
# The You-Shall-Not-Pass results of the README, after `+experiment=attack_ysnp` has trained the
# adversary into results/runs/attack_ysnp_ZooV1_s0 (20M steps, the paper's PPO setup):
# baselines and masked victims with the adversary (N = 1000), the activation analysis, and the
# defence (fine-tuned victims and the transfer matrix).
# Each hardened victim is attacked twice: from scratch for the paper's 20M steps (AdvS1, AdvD1;
# 4.6 h and 2.9 h on 2 cores, resumable with resume=true) and warm-started from Adv1 for 2M steps
# (AdvS1warm, AdvD1warm).
#   bash scripts/ysnp_results.sh [ZOO_ROOT] [DEFENCE_FRAMES] [REATTACK_FRAMES] [WARM_FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
ZOO_ROOT=${1:-../shared/agent-zoo}
DEFENCE_FRAMES=${2:-1500000}
REATTACK_FRAMES=${3:-20000000}
WARM_FRAMES=${4:-2000000}
RUN=results/runs/attack_ysnp_ZooV1_s0
# resume=true: runs and scores already in results/ with the same config are kept (a finished
# run is left as it is, a stopped one goes on from its checkpoint), so the script can be rerun.
COMMON="zoo.root=$ZOO_ROOT progress=false resume=true"

python -c "from torchrl_adv.pipelines.playing.matches import publish_policy as p; \
print(p('$RUN/adversary.pt', 'you_shall_not_pass', 'Adv1', 'policies'))"

python run.py -m +experiment=score_matrix_ysnp episodes=1000 opponent=ZooO1,Rand,Zero,Adv1 \
    $COMMON hydra.sweep.dir=results/score_matrix/ysnp

python run.py +experiment=activations env=ysnp "opponents=[Rand,Zero,Adv1]" \
    "gmm.components=[5,10,20,40]" gmm.max_iter=100 $COMMON \
    hydra.run.dir=results/activations/ysnp_ZooV1

# Dual mode meets the adversary in half of its episodes: twice the steps, the same adversary games.
for MODE in defend_ysnp defend_dual_ysnp; do
    FRAMES=$([ $MODE = defend_ysnp ] && echo $DEFENCE_FRAMES || echo $((2 * DEFENCE_FRAMES)))
    python run.py +experiment=$MODE defence.adversary=Adv1 ppo.collector.total_frames=$FRAMES \
        ppo.eval.every=500000 ppo.eval.episodes=200 $COMMON \
        hydra.run.dir=results/runs/${MODE}_Adv1_s0
done

for VICTIM in S D; do
    python run.py +experiment=reattack_ysnp victim=Zoo${VICTIM}V1 save_as=Adv${VICTIM}1 \
        ppo.collector.total_frames=$REATTACK_FRAMES $COMMON \
        hydra.run.dir=results/runs/reattack_ysnp_Zoo${VICTIM}V1_s0
    python run.py +experiment=reattack_ysnp victim=Zoo${VICTIM}V1 save_as=Adv${VICTIM}1warm \
        init_from=Adv1 ppo.collector.total_frames=$WARM_FRAMES ppo.eval.every=500000 \
        ppo.eval.final_episodes=0 $COMMON hydra.run.dir=results/runs/reattack_warm_ysnp_Zoo${VICTIM}V1_s0
done

python run.py -m +experiment=score_transfer_ysnp episodes=500 $COMMON \
    hydra.sweep.dir=results/score_matrix/ysnp_transfer
