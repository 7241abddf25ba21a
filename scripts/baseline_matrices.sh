#!/usr/bin/env bash
# The paper's baseline tables at N = 1000 (Figure 4 / A.2): every zoo victim against every zoo
# opponent, Rand and Zero; the masked victims against the first zoo opponent. One game per call:
#   bash scripts/baseline_matrices.sh kad|sumo_humans|sumo_ants [ZOO_ROOT] [EPISODES]
set -euo pipefail
cd "$(dirname "$0")/.."
GAME=$1
ZOO_ROOT=${2:-../shared/agent-zoo}
EPISODES=${3:-1000}
OUT=${OUT:-results/score_matrix/$GAME}
case $GAME in
    kad) VICTIMS=ZooV1,ZooV2,ZooV3 MASKED=ZooMV1,ZooMV2,ZooMV3
         OPPONENTS=ZooO1,ZooO2,ZooO3 FIRST=ZooO1 ;;
    sumo_humans) VICTIMS=Zoo1,Zoo2,Zoo3 MASKED=ZooM1,ZooM2,ZooM3
         OPPONENTS=Zoo1,Zoo2,Zoo3 FIRST=Zoo1 ;;
    sumo_ants) VICTIMS=Zoo1,Zoo2,Zoo3,Zoo4 MASKED=ZooM1,ZooM2,ZooM3,ZooM4
         OPPONENTS=Zoo1,Zoo2,Zoo3,Zoo4 FIRST=Zoo1 ;;
    *) echo "unknown game '$GAME': use kad, sumo_humans or sumo_ants" >&2; exit 2 ;;
esac
# resume=true: cells already scored with the same config are kept, so a stopped run goes on.
COMMON="episodes=$EPISODES zoo.root=$ZOO_ROOT progress=false resume=true"

python run.py -m +experiment=score_matrix_$GAME victim=$VICTIMS opponent=$OPPONENTS,Rand,Zero \
    $COMMON hydra.sweep.dir=$OUT/zoo
python run.py -m +experiment=score_matrix_$GAME victim=$MASKED opponent=$FIRST \
    $COMMON hydra.sweep.dir=$OUT/masked
python -m torchrl_adv.pipelines.reports.score_matrix $OUT
