# The stage runner of experiments/gpu_run.sh and experiments/gpu_targets.sh (sourced, not run):
# each script sets OUT, STAGES and W and defines cmd_of (a stage's command line) and cap_of
# (its time limit, s), then calls `run_stages`.
#
# `run_stages`: the console script without the install, the machine record ($OUT/env.json),
# then every stage with a cold JAX compilation cache and min(its cap, time left before
# DEADLINE_S, default 560) seconds; a stage with less than 30 s left is skipped. Each stage's
# rc and wall time go to stages.jsonl, and $OUT/results.tar.gz is rebuilt after every stage.

pack() {
  (cd "$W" && find . -type f ! -path './bin/*' ! -path '*/chunks/*' ! -path './cache_*' \
     -size -3M | sort | tar czf "$OUT/results.tar.gz" -T -)
  cp "$W/stages.jsonl" "$OUT/" 2>/dev/null
  [ -f "$W/prof/bench_profile.png" ] && cp "$W/prof/bench_profile.png" "$OUT/"
  return 0
}

cap_or_override() {  # CAP_<stage>=seconds replaces the stage's cap
  v="CAP_$1"
  if [ -n "${!v:-}" ]; then echo "${!v}"; else cap_of "$1"; fi
}

run_stages() {
  mkdir -p "$W" "$OUT" "$W/bin"
  local start deadline root
  start=$(date +%s)
  deadline=${DEADLINE_S:-560}
  export PYTHONUNBUFFERED=1
  root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
  export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
  if ! command -v hphjax >/dev/null 2>&1; then  # the console script, without the install
    printf '#!/bin/sh\nexec python3 -m hphjax.cli "$@"\n' > "$W/bin/hphjax"
    chmod +x "$W/bin/hphjax"
    export PATH="$W/bin:$PATH"
  fi
  python3 - > "$W/env.json" <<'PY'
import json, os, platform, subprocess
from importlib.metadata import version
v = {k: version(k) for k in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")}
import jax
v["devices"] = [str(d) for d in jax.devices()]
v["device_kind"] = jax.devices()[0].device_kind
v["python"] = platform.python_version()
v["cpu_count"] = os.cpu_count()
try:
    v["nvidia_smi"] = subprocess.run(
        ["nvidia-smi", "--query-gpu=name,memory.total,driver_version,clocks.max.sm",
         "--format=csv,noheader"], capture_output=True, text=True).stdout.strip()
except OSError:
    pass
print(json.dumps(v, indent=1))
PY
  cat "$W/env.json"
  cp "$W/env.json" "$OUT/"
  local st c left cap lim t0 t1 rc wall
  for st in $STAGES; do
    c=$(cmd_of "$st") || { echo "unknown stage $st"; continue; }
    left=$((deadline - ($(date +%s) - start)))
    cap=$(cap_or_override "$st")
    lim=$(( cap < left ? cap : left ))
    if [ "$lim" -lt 30 ]; then
      echo "=== $st: skipped ($left s left)"
      echo "{\"stage\": \"$st\", \"skipped\": true, \"left_s\": $left}" >> "$W/stages.jsonl"
      continue
    fi
    echo "=== $st (limit $lim s): $c"
    export HPHJAX_JAX_CACHE="$W/cache_$st"  # cold: the wall includes the compile
    t0=$(date +%s.%N)
    timeout -k 10 "$lim" $c > "$W/$st.stdout"
    rc=$?
    t1=$(date +%s.%N)
    wall=$(python3 -c "print(round($t1 - $t0, 2))")
    echo "=== $st: rc=$rc wall=${wall} s"
    tail -c 1500 "$W/$st.stdout"; echo
    printf '{"stage": "%s", "rc": %d, "wall_s": %s, "limit_s": %d, "command": "%s"}\n' \
      "$st" "$rc" "$wall" "$lim" "$c" >> "$W/stages.jsonl"
    pack
  done
  echo "=== done in $(( $(date +%s) - start )) s"
  pack
}
