# The shipped configs (issue 21), 2026-12-17, this 2-core CPU (shared), jax 0.10.2, mujoco/mjx 3.17.0.
# HyQ source filters: the CPU-tuned tied config and the GPU-tuned one; Go1: the CPU-tuned one.
export JAXSLIP_CACHE_DIR=/tmp/jaxslip-cache-ship
J="python -m jaxslip.cli"
# held-out rollouts of a seed no one tuned or chose on (CPU, MJX float32)
$J simulate --robot hyq --scenario random --rollouts 40 --seconds 10 --seed 21 --out /tmp/ship-data/hyq_heldout_s21 --batch 8
$J simulate --robot go1 --scenario random --rollouts 40 --seconds 10 --seed 21 --out /tmp/ship-data/go1_heldout_s21 --batch 8
# operating points: HyQ on tune64 (seed 8, experiments/README.md "False alarms"), Go1 on
# its earlier held-out set (seed 1, go1_cpu_2026-12-17/run.sh); 37 / 4 min wall here
python experiments/ship_configs.py choose experiments/results/cpu_estimator_grid/tuned48_tied.json \
  /tmp/fa-data/tune64 /tmp/ship-out/hyq_chosen.json experiments/results/gpu_estimator_2026-12-15/tuned_estimator.json
python experiments/ship_configs.py choose experiments/results/go1_cpu_2026-12-17/tuned.json /tmp/go1data/test /tmp/ship-out/go1_chosen.json
ev() {  # name config data
  for g in all crawl trot; do
    $J evaluate --config $2 --data $3 --json eval_$1_$g.json $( [ $g != all ] && echo --gait $g )
  done
}
ev hyq_shipped /tmp/ship-out/hyq_chosen.json /tmp/ship-data/hyq_heldout_s21
ev go1_shipped /tmp/ship-out/go1_chosen.json /tmp/ship-data/go1_heldout_s21
ev hyq_tied experiments/results/cpu_estimator_grid/tuned48_tied.json /tmp/ship-data/hyq_heldout_s21
ev hyq_gpu experiments/results/gpu_estimator_2026-12-15/tuned_estimator.json /tmp/ship-data/hyq_heldout_s21
ev go1_tuned experiments/results/go1_cpu_2026-12-17/tuned.json /tmp/ship-data/go1_heldout_s21
ev hyq_shipped_s7 /tmp/ship-out/hyq_chosen.json /tmp/fa-data/heldout64  # the study's held-out set
# held-out numbers into the provenance, written where they ship
python experiments/ship_configs.py held-out /tmp/ship-out/hyq_chosen.json /tmp/ship-data/hyq_heldout_s21 /tmp/ship-out/hyq_s21.json eval_hyq_shipped_{all,crawl,trot}.json
python experiments/ship_configs.py held-out /tmp/ship-out/hyq_s21.json /tmp/fa-data/heldout64 jaxslip/configs/hyq.json eval_hyq_shipped_s7_{all,crawl,trot}.json --key held_out_2
python experiments/ship_configs.py held-out /tmp/ship-out/go1_chosen.json /tmp/ship-data/go1_heldout_s21 jaxslip/configs/go1.json eval_go1_shipped_{all,crawl,trot}.json
# ablation: the shipped configs with the flag gate off (φ 1), same θ and D
for n in hyq go1; do
  python -c "
from jaxslip.detect import runtime
import numpy as np
c = runtime.load_config('$n')
p = c.params._replace(flag_contact_fraction=np.float64(1.0))
runtime.save_config(runtime.Config(c.detector, p, c.contact_f_min, {'note': 'phi 1 ablation'}, c.robot), '/tmp/ship-out/${n}_phi1.json')"
  ev ${n}_shipped_phi1 /tmp/ship-out/${n}_phi1.json /tmp/ship-data/${n}_heldout_s21
done
# the demo (README "The two commands"), then the shipped and the demo-tuned config per gait
# on its 8 held-out rollouts (seed 1)
$J demo --out /tmp/ship-demo
for g in crawl trot; do
  $J evaluate --config hyq --data /tmp/ship-demo/data_test --gait $g --json eval_demo_hyq_$g.json
  $J evaluate --config /tmp/ship-demo/tuned.json --data /tmp/ship-demo/data_test --gait $g --json eval_demo_tuned_$g.json
done
