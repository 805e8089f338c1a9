#!/bin/bash
# Issue 31 item 0 on the GPU: is the recorded joint torque of a Warp rollout MJX's now
# (simulate.delivered_torque), and does a thesis tune on a Warp dataset see stance again?
# Four device calls, from the repo root (stages 1-4: the packages, benchmarks/device_setup.sh,
# whose header says what the carried .whl and .wp1..4 are):
#
#   run(carry=[".whl", ".wp1"], command="bash benchmarks/warp_tau_device.sh 1")
#   run(carry=[".wp2"], command="bash benchmarks/warp_tau_device.sh 2")
#   run(carry=[".wp3"], command="bash benchmarks/warp_tau_device.sh 3")
#   run(carry=[".wp4"], command="bash benchmarks/warp_tau_device.sh 4", timeout_s=600)
#
# Stage 4: N (1024) rollouts x S (2) s of `random`, seed 7, with MJX and with Warp;
# benchmarks/warp_tau.py compares them key by key ($OUT/warp_tau.json); then a thesis
# `tune --data` on each (60 steps), whose validation F1 and config come back.
set -o pipefail
stage=$1
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache
N=${N:-1024}; S=${S:-2}
date -u
case $stage in
1|2|3) bash benchmarks/device_setup.sh "$stage" ;;
4)
  bash benchmarks/device_setup.sh 4 || exit $?
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55  # Warp allocates beside JAX's pool
  git log -1 --format='commit %H' 2>/dev/null; git status --short 2>/dev/null | head -20
  for p in mjx warp; do
    /usr/bin/time -f "$p simulate %e s" python3 -m jaxslip.cli simulate --scenario random \
      --rollouts $N --seconds $S --seed 7 --batch $N --physics $p --out /tmp/d_$p 2>&1 \
      | grep -v "step/s" | tail -3
  done
  python3 benchmarks/warp_tau.py /tmp/d_mjx /tmp/d_warp --json $OUT/warp_tau.json
  for p in mjx warp; do
    /usr/bin/time -f "$p tune %e s" python3 -m jaxslip.cli tune --data /tmp/d_$p \
      --out $OUT/tuned_$p.json --steps 60 --no-grid --allow-zero-f1 2>&1 | grep -v "step/s\|it/s" | tail -8
  done
  ;;
esac
