#!/bin/bash
# Issue 31 on the GPU: the data path at the GPU's pace. Six device calls on one warm machine,
# from the repo root (stages 1-4 run benchmarks/warp_tau_device.sh's, whose packages are
# benchmarks/device_setup.sh's: carried .whl, .wp1..4):
#
#   run(carry=[".whl", ".wp1"], command="bash benchmarks/data_path_device.sh 1")
#   run(carry=[".wp2"], command="bash benchmarks/data_path_device.sh 2")
#   run(carry=[".wp3"], command="bash benchmarks/data_path_device.sh 3")
#   run(carry=[".wp4"], command="bash benchmarks/data_path_device.sh 4", timeout_s=600)
#   run(command="bash benchmarks/data_path_device.sh 5", timeout_s=600)
#   run(command="bash benchmarks/data_path_device.sh 6", timeout_s=600)
#
# 4: warp-lang installed; item 0: the recorded torques of Warp and MJX, one seed, key by key
#    (benchmarks/warp_tau.py, $OUT/warp_tau.json), and a thesis tune on each dataset;
#    then --deterministic: two MJX runs of one seed, chunk bytes compared, and its cost.
# 5: e2e 4096 x 10 s `tune --simulate random` (MJX), cold and warm, on the device path (the
#    default now), and the same warm with --save-data (the host and disk path, the baseline
#    of the same machine): $OUT/e2e_device.json, $OUT/e2e_host.json.
# 6: the same e2e with --physics warp (cold, warm): $OUT/e2e_warp.json; dataset bytes per
#    rollout-second of the default record (from stage 4's datasets).
set -o pipefail
stage=$1
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache
date -u
fresh() { [ -d /tmp/site/warp ] || { echo "FRESH MACHINE (run stages 1-4 again)"; exit 5; }; }
case $stage in
1|2|3) bash benchmarks/warp_tau_device.sh "$stage" ;;
4)
  bash benchmarks/warp_tau_device.sh 4 || exit $?
  for run in a b; do
    /usr/bin/time -f "deterministic $run %e s" python3 -m jaxslip.cli simulate --scenario random \
      --rollouts 1024 --seconds 1 --seed 7 --batch 1024 --deterministic --out /tmp/det_$run \
      2>&1 | grep -v "step/s" | tail -2
  done
  for run in a b; do
    /usr/bin/time -f "default $run %e s" python3 -m jaxslip.cli simulate --scenario random \
      --rollouts 1024 --seconds 1 --seed 7 --batch 1024 --out /tmp/nondet_$run \
      2>&1 | grep -v "step/s" | tail -2
  done
  for kind in det nondet; do
    if cmp -s /tmp/${kind}_a/chunk_00000.npz /tmp/${kind}_b/chunk_00000.npz; then
      echo "$kind: the two runs' chunks are bitwise equal"
    else
      echo "$kind: the two runs' chunks differ"
    fi
  done
  ;;
5)
  fresh
  timeout 560 python3 benchmarks/e2e.py --rollouts 4096 --seconds 10 --runs 2 \
    --logs $OUT/e2e_device --out $OUT/e2e_device.json 2>&1 | tail -8
  ;;
6)
  fresh
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55  # Warp allocates beside JAX's pool
  timeout 300 python3 benchmarks/e2e.py --rollouts 4096 --seconds 10 --runs 2 \
    --logs $OUT/e2e_warp --out $OUT/e2e_warp.json -- --physics warp 2>&1 | tail -8
  timeout 240 python3 benchmarks/e2e.py --rollouts 4096 --seconds 10 --runs 1 \
    --cache /tmp/jaxslip-cache-host --logs $OUT/e2e_host --out $OUT/e2e_host.json \
    -- --save-data /tmp/e2e_saved 2>&1 | tail -4
  du -sb /tmp/d_mjx /tmp/e2e_saved 2>/dev/null
  ;;
*) echo "stage 1..6"; exit 2 ;;
esac
