set -x
export JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache-main
J="/work/main/.venv/bin/python -m jaxslip.cli"
$J simulate --robot go1 --scenario random --rollouts 48 --seconds 10 --seed 0 --out /tmp/go1data/train --batch 16
$J simulate --robot go1 --scenario random --rollouts 32 --seconds 10 --seed 1 --out /tmp/go1data/test --batch 16
$J tune --data /tmp/go1data/train --detector estimator --out /tmp/go1data/tuned.json --steps 150 --batch-rollouts 4
for g in "" crawl trot; do
  $J evaluate --config /tmp/go1data/tuned.json --data /tmp/go1data/test --json /tmp/go1data/eval_${g:-all}.json ${g:+--gait $g}
done
