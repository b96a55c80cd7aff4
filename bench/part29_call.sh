#!/usr/bin/env bash
# One device call of suite part 29 (the scaling comparison) run detached: every call of a sitting
# is the same command,
#
#   bash bench/part29_call.sh "$OUT" $(($(date +%s) + 575))     # OUT, END (epoch seconds)
#
# It installs the carried wheels once per machine (.wheels, .wheels_tfds, .wheels_orbax, .gl:
# bench/device_wheels.sh), starts part 29 in its own process session the first time
# (bench/detached.sh, SWEEP_BOX=2400 COLLECT_S=600, QUICK_FLAGS as given, default 10000 steps),
# follows it until 15 s before END, then copies into OUT what a later session needs if the
# machine goes: the suite's logs (follow.log, the steps' logs), the trainings' last lines
# (runs.log), the builds' reports (builds.txt) and the results tarball once the suite has packed
# it, else the evaluations finished so far and the trained runs' runs.json (evals.tar.gz: what
# `experiments.scaling --merge` reads). SUITE (default bench/gpu_suite.sh;
# set, nothing is installed), WORK (/tmp/scaling, the experiment's --out) and R29 (/tmp/r29, the
# suite's OUT) are for tests.
set -uo pipefail
out="${1:?OUT}" end="${2:?END (epoch seconds)}"
suite="${SUITE:-bench/gpu_suite.sh}" work="${WORK:-/tmp/scaling}" r29="${R29:-/tmp/r29}"
mkdir -p "$out"
if [ -z "${SUITE:-}" ] && [ ! -f /tmp/pk/.done ]; then
  pip install --no-deps --target /tmp/pk .wheels/*.whl .wheels_tfds/*.whl > /dev/null 2>&1
  tar xJf .wheels_orbax/*.tar.xz -C /tmp/pk
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
  touch /tmp/pk/.done
fi
export PYTHONPATH="$PWD:/tmp/pk${PYTHONPATH:+:$PYTHONPATH}"
SWEEP_BOX=${SWEEP_BOX:-2400} COLLECT_S=${COLLECT_S:-600} \
  QUICK_FLAGS=${QUICK_FLAGS:---config.train.steps=10000} \
  bash bench/detached.sh start s29 bash "$suite" "$r29" 29
left=$((end - $(date +%s) - 15))
[ "$left" -lt 1 ] && left=1
bash bench/detached.sh follow s29 "$left" 2>&1 | grep -v -i "import warp" > "$out/follow.log"
rc=${PIPESTATUS[0]}
for f in "$work"/runs/*/train.log; do
  [ -f "$f" ] || continue
  echo "== $f"
  tr '\r' '\n' < "$f" | grep -v -i "warp\|Delay kernel" | tail -n 3
done > "$out/runs.log" 2>&1
for f in "$work"/data/*/*/*/*/build_report.json; do
  [ -f "$f" ] || continue
  python3 -c "import json, sys; r = json.load(open(sys.argv[1])); print(sys.argv[1], {k: r.get(k)
      for k in ('build_s', 'readers', 'episodes_read', 'steps')})" "$f"
done > "$out/builds.txt" 2>&1
cp "$r29"/*.log "$out"/ 2> /dev/null
if [ -f "$r29/scaling.tar.gz" ]; then
  cp "$r29/scaling.tar.gz" "$out"/
elif ls -d "$work"/eval_* > /dev/null 2>&1; then
  (cd / && find "${work#/}"/eval_* "${work#/}"/runs.json -type f \( -name "*.json" -o \
       -name "*.csv" -o -name "*.md" \) -size -4096k 2> /dev/null | tar czf "$out/evals.tar.gz" -T -)
fi
tail -c 3000 "$out/follow.log"
tail -c 1500 "$out/runs.log"
exit "$rc"
