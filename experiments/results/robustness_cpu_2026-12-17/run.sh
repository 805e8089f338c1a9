set -x
export JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache-main
J="/work/main/.venv/bin/python -m jaxslip.cli"
cd /work/main
$J simulate --scenario random --rollouts 32 --seconds 8 --seed 8 --batch 16 --randomize all --out /tmp/rob/train_rand
$J simulate --scenario random --rollouts 32 --seconds 8 --seed 8 --batch 16 --out /tmp/rob/train_nom
$J tune --data /tmp/rob/train_rand --detector estimator --out /tmp/rob/tuned_rand.json --steps 150 --batch-rollouts 4
$J tune --data /tmp/rob/train_nom --detector estimator --out /tmp/rob/tuned_nom.json --steps 150 --batch-rollouts 4
