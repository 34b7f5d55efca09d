#!/bin/bash
# usage: run_probe.sh REPO OUTFILE
export PJRT_NPROC=4 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false PYTHONPATH=$1
cd "$(dirname "$0")"
for c in "paper:1 1.21 0.5 sof" "paper:2 0.51 none sof" "paper:3 0.5 none sof" "own:1 4.0 none sof" "own:2 4.0 0.3 sof" "paper:2 0.57 none dof 2" "paper:3 0.5 none dof 4" "own:3 4.0 none sof" "own:4 4.0 0.3 sof"; do
  python scs_probe.py $c >> $2 2>>$2.err
done
echo DONE >> $2
