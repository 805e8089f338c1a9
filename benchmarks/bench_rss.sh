#!/bin/bash
# Peak host RSS of `jaxslip tune --simulate` against rollouts: the device path (the default:
# each chunk reduced where it is simulated) and the host path (--save-data: every record on
# the host and on disk). Usage: bash benchmarks/bench_rss.sh [SECONDS] [ROLLOUTS...]
# Prints one line per run: path, rollouts, peak RSS [MB], wall [s].
S=${1:-1}; shift; N=${*:-8 32 128}
work=$(mktemp -d)
for n in $N; do
  for path in device host; do
    extra=(); [ $path = host ] && extra=(--save-data "$work/d_$n")
    /usr/bin/time -f "$path $n %M %e" -o "$work/t" python3 -m jaxslip.cli tune --simulate random \
      --rollouts "$n" --seconds "$S" --sim-batch 32 --steps 5 --eval-every 5 --no-grid \
      --allow-zero-f1 --out "$work/t_${path}_$n.json" "${extra[@]}" >/dev/null 2>&1 \
      || { echo "$path $n failed"; continue; }
    read -r p r kb wall < "$work/t"; echo "$p $r $((kb / 1024)) MB $wall s"
  done
done
rm -rf "$work"
