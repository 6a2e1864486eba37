#!/usr/bin/env bash
# The study of docs/distributed.md: the paper's example on the fixture
# networks at theta = 2, 7, 15, emulation and the sampled-data redesign, over
# the sampling period, delay and loss. Run from the repository root after
# `cargo build --release`; prints one line a run:
#   theta observer case status gap(I_xr - I_xc) observer-error-at-t_end
set -u
B=./target/release/cbdo
F=closed-loop/tests/fixtures/scipy
mkdir -p /tmp/st
for th in 2 7 15; do
  $B design --physical $F/demo47.csv --comm $F/demo47.comm.csv --theta $th --out /tmp/st/p$th.json >/dev/null
done
one() { # design observer label extra...
  local d=$1 o=$2 label=$3; shift 3
  local out=/tmp/st/run-$$-$RANDOM
  $B run $d --samples 11 --observer $o --out $out "$@" >/dev/null 2>&1
  python3 -c "import json;s=json.load(open('$out/summary.json'));print('$label', s['status'], '%.4g'%s['gap'], '%.3e'%s['observer_error_final'])"
  rm -rf $out
}
for th in 2 7 15; do
  $B simulate /tmp/st/p$th.json --out /tmp/st/sim$th >/dev/null 2>&1
  python3 -c "import json;s=json.load(open('/tmp/st/sim$th/summary.json'));print('$th continuous -', s['status'], '%.4g'%s['gap'], '%.3e'%s['observer_error_final'])"
  for o in emulation discrete; do
    for h in 1e-4 2e-4 5e-4 1e-3 1e-2 1e-1 5e-1; do one /tmp/st/p$th.json $o "$th $o h=$h" --period $h; done
  done
done
for o in emulation discrete; do
  for dl in 1e-4 5e-4 1e-3 5e-3; do one /tmp/st/p15.json $o "15 $o delay=$dl" --period 1e-4 --delay $dl; done
  for p in 0.01 0.1 0.3; do one /tmp/st/p15.json $o "15 $o loss=$p" --period 1e-4 --loss $p --seed 1; done
done
