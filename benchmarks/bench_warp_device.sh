#!/bin/bash
# Device stages for benchmarks/bench_warp.py (issue 24): the full rollout on MuJoCo Warp against
# MJX, one H100. Run from the repo root as four back-to-back device calls (a warm machine keeps
# /tmp between calls for its idle time, 30 s: prepare all four before the first):
#
#   run(carry=[".whl1"], command="bash benchmarks/bench_warp_device.sh 1")   # mujoco, mjx wheels
#   run(carry=[".wp1"],  command="bash benchmarks/bench_warp_device.sh 2")   # warp-lang, part 1/3
#   run(carry=[".wp2"],  command="bash benchmarks/bench_warp_device.sh 3")   # part 2/3
#   run(carry=[".wp3"],  command="bash benchmarks/bench_warp_device.sh 4", timeout_s=600)
#   run(command="bash benchmarks/bench_warp_device.sh 5", timeout_s=600)  # e2e, --physics warp
#   run(carry=[".base"], command="bash benchmarks/bench_warp_device.sh 6", timeout_s=600)
#       # e2e, --physics mjx; bench_load.py against .base (a baseline's jaxslip/ package)
#   run(command="bash benchmarks/bench_warp_device.sh 7", timeout_s=300)  # op-level profile
#   run(carry=[".whl1"], command="T=240 bash benchmarks/bench_warp_device.sh 8")  # 1 + e2e mjx
#
# Stages 5 and 6: benchmarks/e2e.py, 4096 x 10 s simulate + tune + export, one cold run (empty
# JAX and Warp caches: e2e.py's cache folder holds both) and one warm run each.
#
# .whl1: mujoco-3.17.0 (cp312), mujoco_mjx-3.17.0, trimesh-5.2.5 wheels; .wp1-.wp3: the three
# parts (part_00..02) of warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl (149 MB does not
# fit one call's 64 MiB carry). Stage 4 takes about 6-7 minutes with a cold cache; what it
# wrote under $OUT comes back even when it is stopped (bench_warp.py saves after every stage).
set -o pipefail
stage=$1
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache
WHEEL=/tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl
SHA=c797f5f4aa9925f676e20dd28e5416fee794499f3f3c0a5b66f2d4dfc2de9e32
ok_site() { [ -d /tmp/site/mujoco/mjx ] || { echo "FRESH MACHINE: /tmp/site missing (stage 1 lost)"; exit 5; }; }
date -u
case $stage in
1)
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site .whl1/*.whl || exit 3
  python3 -c "import jax, mujoco; from mujoco import mjx; print('ok', mujoco.__version__, jax.__version__, jax.devices())" || exit 4
  ;;
2) ok_site; mkdir -p /tmp/parts && cp .wp1/* /tmp/parts/ && ls -la /tmp/parts ;;
3) ok_site; cp .wp2/* /tmp/parts/ && ls -la /tmp/parts ;;
4)
  ok_site; cp .wp3/* /tmp/parts/ || exit 6
  cat /tmp/parts/part_* > $WHEEL
  echo "$SHA  $WHEEL" | sha256sum -c || exit 6
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site $WHEEL || exit 7
  python3 -c "import warp as wp; wp.init(); print('warp', wp.config.version, wp.get_cuda_device_count())" || exit 8
  # Warp allocates beside JAX's pool (bench_physics.py ran with 0.5)
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55
  timeout ${T:-470} python3 benchmarks/bench_warp.py --physics warp mjx \
    --batches ${BATCHES:-1024 4096 8192 16384 65536} --chunk 200 --repeats 2 --bare 8192 --repro 1024 \
    --study ${STUDY:-4096} --study-seconds 10 --budget-s ${B:-380} \
    --out $OUT/bench_warp.json --study-out $OUT/study.npz 2>&1 | grep -v "^Module " | tee $OUT/log.txt
  [ -f $OUT/study.npz ] && python3 benchmarks/solver_labels.py $OUT/study.npz --ref mjx \
    --out $OUT/labels.json 2>&1 | tee -a $OUT/log.txt
  ;;
5|6)
  ok_site
  [ $stage = 5 ] && phys=warp || phys=mjx
  [ $phys = warp ] && { python3 -c "import warp" || exit 8; }
  [ $phys = mjx ] && [ -d .base/jaxslip ] && timeout 150 python3 benchmarks/bench_load.py \
    --rollouts 2048 --steps 10000 --repeats 2 --against .base --out $OUT/bench_load.json 2>&1 | tail -3
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55
  [ $phys = mjx ] && limit=420 || limit=570
  timeout $limit python3 benchmarks/e2e.py --rollouts 4096 --seconds 10 --runs 2 \
    --logs $OUT/e2e_$phys --out $OUT/e2e_$phys.json -- --physics $phys 2>&1 | tee $OUT/e2e_$phys.txt
  ;;
7)  # where the full rollout's step goes, op by op: XLA's command buffers off (issue 24, item 3)
  ok_site
  # --batches 8192: the profile runs the full program at --solver-batch, which only a batch of
  # the curve compiles (an empty --batches gave "profile failed: KeyError('full 8192')")
  timeout 280 python3 benchmarks/bench_simulate.py --batches 8192 --solvers --solver-batch 8192 \
    --c-rollouts 0 --profile --no-command-buffers --out $OUT/profile.json 2>&1 \
    | grep -v "^Module " | tail -40 | tee $OUT/profile.log
  ;;
8)  # one call when little device time is left: the wheels (.whl1), then e2e --physics mjx,
    # cold and warm, cut at ${T:-240} s (e2e.py saves after each run)
  bash "$0" 1 || exit $?
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.55
  timeout ${T:-240} python3 benchmarks/e2e.py --rollouts 4096 --seconds 10 --runs 2 \
    --logs $OUT/e2e_mjx --out $OUT/e2e_mjx.json -- --physics mjx 2>&1 | tee $OUT/e2e_mjx.txt
  ;;
*) echo "stage 1..8"; exit 2 ;;
esac
