#!/bin/bash
# One device session (2026-12-17): issue 19's Go1 walking at 128 rollouts per gait, issue 22's
# throughput and robustness matrix at GPU scale. Two back-to-back calls on one H100/H200:
#
#   run(carry=[".whl1"], command="bash experiments/gpu_session.sh walk")    # wheels, walking, bench
#   run(command="bash experiments/gpu_session.sh robust", timeout_s=600)  # the matrix
#
# .whl1: mujoco-3.17.0 (cp312), mujoco_mjx-3.17.0 wheels (the image has JAX with CUDA, not
# mujoco). Everything lands under $OUT; each stage saves as it goes.
set -o pipefail
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache
J="python3 -m jaxslip.cli"
date -u
case $1 in
walk)
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site .whl1/mujoco-*.whl .whl1/mujoco_mjx-*.whl || exit 3
  python3 -c "import jax, mujoco; print('ok', mujoco.__version__, jax.__version__, jax.devices())" || exit 4
  for r in go1 hyq; do
    timeout 200 python3 benchmarks/bench_walking.py --robot $r --per-gait 128 --ice 128 \
      --seconds 10 --out $OUT/walking_$r.json 2>&1 | grep -v "^Module " | tail -40 | tee $OUT/walking_$r.log
  done
  timeout 150 python3 benchmarks/bench_randomize.py --batch 4096 --steps 1000 --repeats 5 \
    --out $OUT/bench_randomize.json 2>&1 | tail -5 | tee $OUT/bench_randomize.log
  ;;
robust)
  [ -d /tmp/site/mujoco/mjx ] || { echo "FRESH MACHINE: /tmp/site missing"; exit 5; }
  D=/tmp/rob; mkdir -p $D
  (
  $J simulate --scenario random --rollouts 1024 --seconds 10 --seed 8 --batch 1024 --randomize all --out $D/train_rand &&
  $J simulate --scenario random --rollouts 1024 --seconds 10 --seed 8 --batch 1024 --out $D/train_nom &&
  $J tune --data $D/train_rand --detector estimator --out $OUT/tuned_rand.json --steps 150 &&
  $J tune --data $D/train_nom --detector estimator --out $OUT/tuned_nom.json --steps 150 &&
  timeout 330 python3 experiments/robustness.py --config nominal=$OUT/tuned_nom.json \
    --config randomized=$OUT/tuned_rand.json --rollouts 256 --seconds 8 --batch 256 \
    --levels target --out $OUT/robustness
  ) 2>&1 | grep -v "^Module \|it/s\]$" | tee $OUT/robust.log
  ;;
*) echo "walk | robust"; exit 2 ;;
esac
