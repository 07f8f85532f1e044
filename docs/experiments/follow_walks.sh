#!/bin/bash
# The 136 follow walks of docs/results-heading.md: the five maps and nine generated buildings
# in five groups, each an `eval follow` run. A developer's aid (about 15 min on 2 cores).
#
#   bash docs/experiments/follow_walks.sh OUT [--fresh | --base N] [eval follow flags ...]
#
# --fresh: the seeds 1000 higher (walks no session has tuned on; thirty-ninth session).
# --base N: the seeds N higher (--base 2000: a third set, forty-first session).
# The generated buildings must exist (`groundstation map generate --seed S --places P --out
# data/maps/unseenS.yaml` for S, P in 99 18, 77 16, 55 14, 33 15, 1218 16, 4242 14, 8181 16,
# 9292 16, 1313 16, 5151 16, 6262 16, 7373 16). Per-walk results: OUT/<group>/walks.jsonl.
set -euo pipefail
out=${1:?usage: follow_walks.sh OUT [--fresh | --base N] [eval follow flags ...]}; shift
base=0
if [ "${1:-}" = "--fresh" ]; then base=1000; shift
elif [ "${1:-}" = "--base" ]; then base=${2:?--base needs a number}; shift 2; fi
d=data/maps
five="maps/lab.yaml maps/ring.yaml maps/office.yaml $d/unseen99.yaml $d/unseen77.yaml"
run() {  # group, seed, walks per map, maps...
  local g=$1 s=$2 n=$3; shift 3
  groundstation eval follow --maps "$@" --n "$n" --seed $((base + s)) --no-ablation --json \
    --out "$out/$g" "${flags[@]}" > "$out/$g.log" 2>&1
}
flags=("$@")
mkdir -p "$out"
run a 0 8 $five
run b 100 4 $five $d/unseen55.yaml
run c 200 8 $d/unseen33.yaml $d/unseen1218.yaml $d/unseen4242.yaml
run d 400 8 $d/unseen8181.yaml $d/unseen9292.yaml $d/unseen1313.yaml
run e 300 8 $d/unseen5151.yaml $d/unseen6262.yaml $d/unseen7373.yaml
python3 - "$out" <<'PY'
import glob, json, sys
rows = [json.loads(l) for f in sorted(glob.glob(sys.argv[1] + "/?/walks.jsonl")) for l in open(f)]
ok = sum(r["in_view"] >= 0.9 for r in rows)
print(f"{len(rows)} walks, {ok} >= 90 % in view, {sum(r['collisions'] for r in rows)} collisions,"
      f" mean {100 * sum(r['in_view'] for r in rows) / len(rows):.1f} %")
for r in rows:
    if r["in_view"] < 0.9 or r["collisions"]:
        print(f"  {r['map']} walk {r['seed']}: {100 * r['in_view']:.1f} %, collisions {r['collisions']}")
PY
