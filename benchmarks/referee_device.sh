#!/bin/bash
# Issue 31 item 4 on the GPU box: C MuJoCo as the referee of MJX's and MuJoCo Warp's label
# statistics (benchmarks/referee.py). Four device calls, from the repo root (stages 1-4: the
# packages, benchmarks/device_setup.sh, whose header says what the carried .whl, .wp1..4 are):
#
#   run(carry=[".whl", ".wp1"], command="bash benchmarks/referee_device.sh 1")
#   run(carry=[".wp2"], command="bash benchmarks/referee_device.sh 2")
#   run(carry=[".wp3"], command="bash benchmarks/referee_device.sh 3")
#   run(carry=[".wp4"], command="bash benchmarks/referee_device.sh 4", timeout_s=600)
#
# Stage 4: N (256) rollouts x S (10) s per gait of `random`, seed 1, through the C closed loop
# (the referee: a converged solve, 100 x 50, tolerance 1e-12; and C at the model's 4 x 8, judged
# too) on all cores but one, and through simulate with MJX and with Warp on the GPU; the rule's
# verdict and table ($OUT/referee.json, $OUT/referee.log). The C side is ~2 x 5.1 M steps at
# ~0.4 ms a step on a core: ~4.5 min on 15 workers. --deadline-s 500 keeps the call inside its
# 10 minutes: C rollouts not done by then are dropped from every side (the JSON's
# rollouts_compared says how many remain). REFEREE_ARGS adds flags (e.g. "--c-candidates"
# alone: no C candidate, the referee only, half the C time).
set -o pipefail
stage=$1
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache
N=${N:-256}; S=${S:-10}
date -u
case $stage in
1|2|3) bash benchmarks/device_setup.sh "$stage" ;;
4)
  bash benchmarks/device_setup.sh 4 || exit $?
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55  # Warp allocates beside JAX's pool
  git log -1 --format='commit %H' 2>/dev/null; git status --short 2>/dev/null | head -20
  nproc; lscpu | grep -m1 'Model name'
  workers=$(( $(nproc) > 1 ? $(nproc) - 1 : 1 ))  # one core for the GPU side's host work
  /usr/bin/time -f "referee %e s" python3 benchmarks/referee.py --rollouts $N --seconds $S \
    --seed 1 --physics mjx warp --workers $workers --deadline-s 500 \
    --out $OUT/referee.json $REFEREE_ARGS 2>&1 | grep -v "step/s" | tee $OUT/referee.log | tail -60
  ;;
esac
