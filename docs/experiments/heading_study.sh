#!/usr/bin/env bash
# The thesis's Table 5.3 grid (2 extractors x 3 estimators) and Table 5.4 label-fraction study
# (1, 5, 20, 100 % labeled; vanilla vs SSL), on the balanced heading data of models/heading.md,
# every run with the same budget: 6 epochs of 1,000 steps of 64 labeled crops (384,000 seen),
# seed 0 (and seeds 1, 2 for the 100 % mobile vanilla and SSL cells), one thread each, two at a time. Usage: bash docs/experiments/heading_study.sh OUTDIR
set -euo pipefail
out=${1:?usage: heading_study.sh OUTDIR}
mkdir -p "$out"
D="--data data/h/train1 data/h/train2 data/h/train3 data/h/train4 --val data/h/val"
B="--epochs 6 --steps-per-epoch 1000 --threads 1"
run() {  # name extractor estimator fraction [seed]
    local lr=2e-3; [ "$2" = base ] && lr=5e-4   # the base extractor does not learn at 2e-3
    local t0=$(date +%s)
    groundstation train heading $D $B --extractor "$2" --estimator "$3" --labeled-fraction "$4" \
        --seed "${5:-0}" --lr $lr --out "$out/$1.pt" > "$out/$1.train.log" 2>&1
    groundstation eval heading --model "$out/$1.pt" --data data/h/test --json > "$out/$1.eval.log" 2>&1
    echo "$1 $(( $(date +%s) - t0 ))s $(tail -1 "$out/$1.eval.log")" >> "$out/results.txt"
}
export -f run; export D B out
# longest first (SSL steps also carry an actor's 32 unlabeled crops)
printf '%s\n' \
    "base-ssl base ssl 1" "mobile-ssl mobile ssl 1" \
    "mobile-ssl-f01 mobile ssl 0.01" "mobile-ssl-f05 mobile ssl 0.05" "mobile-ssl-f20 mobile ssl 0.2" \
    "base-vanilla base vanilla 1" "base-rnn base rnn 1" "mobile-vanilla mobile vanilla 1" "mobile-rnn mobile rnn 1" \
    "mobile-vanilla-f01 mobile vanilla 0.01" "mobile-vanilla-f05 mobile vanilla 0.05" "mobile-vanilla-f20 mobile vanilla 0.2" \
    "mobile-vanilla-s1 mobile vanilla 1 1" "mobile-ssl-s1 mobile ssl 1 1" \
    "mobile-vanilla-s2 mobile vanilla 1 2" "mobile-ssl-s2 mobile ssl 1 2" |
    xargs -P 2 -L 1 bash -c 'run "$@"' _
