#!/bin/bash
export PJRT_NPROC=4 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false PYTHONPATH=/work/wt/bigh PROBE_CONT=$2
cd "$(dirname "$0")"
for c in "paper:2 0.51 none sof" "paper:3 0.5 none sof" "paper:2 0.57 none dof 2" "paper:3 0.5 none dof 4" "own:1 4.0 none sof" "own:2 4.0 0.3 sof"; do
  python scs_probe.py $c >> $1 2>>$1.err
done
echo DONE >> $1
