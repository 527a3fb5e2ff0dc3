#!/usr/bin/env bash
# The GPU measurements of docs/performance_gpu.md that `gpu_run.sh` leaves open, each stage an
# `hphjax` CLI run as a user would type it (float64 unless named f32):
#
#   smoke   a 2-vehicle, 20-step rollout (the install works; not in the default list)
#   grad    the batched spectral-radius gradient vs the forward evaluation, 64 cells (<= 4x)
#   f32     rollout throughput, float32, batch 1, 4, 16, ..., 65536, 131072   (>= 3e7 steps/s)
#   f64     the same in float64
#   prof    op profile of the float64 step (bench --suite profile) and its figure
#   id256   the 256 x 256 Gamera map, thesis identification                  (< 60 s wall)
#   fl64    the --floquet map's time by stage at 64 x 64 (one device step of 4,096 cells, the
#           256 x 256 map's chunk): rollout, identification, orbit, monodromy, host transfer,
#           store
#
# Maps and gradient: the thesis's fig. 4.14 set-up (Gamera, no ground, 5 deg initial roll).
# Every stage starts with an empty JAX compilation cache, so its wall time includes the
# compile.
#
#   experiments/gpu_targets.sh OUT [STAGE ...]
#
# DEADLINE_S (default 560): the whole run ends by then; a stage gets min(its cap, time left)
# and is skipped with less than 30 s left; CAP_<stage>=seconds replaces a stage's cap.
# OUT receives results.tar.gz (each stage's bench.json / sweep JSON, stdout and figures;
# rebuilt after every stage), env.json, stages.jsonl (rc and wall time per stage) and
# log.txt (every stage's progress lines).
set -u
OUT=${1:?usage: gpu_targets.sh OUT [STAGE ...]}
shift
STAGES=${*:-grad f32 prof id256 fl64 f64}
W=${GPU_RUN_WORK:-/tmp/gpu_targets}
mkdir -p "$W" "$OUT" "$W/bin"
START=$(date +%s)
DEADLINE=${DEADLINE_S:-560}
export PYTHONUNBUFFERED=1
ROOT=$(cd "$(dirname "$0")/.." && pwd)
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
if ! command -v hphjax >/dev/null 2>&1; then  # the console script, without the install
  printf '#!/bin/sh\nexec python3 -m hphjax.cli "$@"\n' > "$W/bin/hphjax"
  chmod +x "$W/bin/hphjax"
  export PATH="$W/bin:$PATH"
fi

S="--preset gamera --set ground.enabled=false --set initial.roll_deg=5"
BATCHES="1 4 16 64 256 1024 4096 16384 65536 131072"

python3 - > "$W/env.json" <<'EOF'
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
EOF
cat "$W/env.json"
cp "$W/env.json" "$OUT/"

pack() {
  (cd "$W" && find . -type f ! -path './bin/*' ! -path '*/chunks/*' ! -path './cache_*' \
     -size -3M | sort | tar czf "$OUT/results.tar.gz" -T -)
  cp "$W/stages.jsonl" "$OUT/" 2>/dev/null
  return 0
}

cmd_of() {  # the stage's command line
  case $1 in
    smoke) echo "hphjax bench --suite rollout --batch 2 --steps 20 --repeat 1 --json --out $W/smoke" ;;
    grad) echo "hphjax bench $S --suite grad --grad-cells 64 --repeat 2 --json --out $W/grad" ;;
    f32) echo "hphjax bench --float32 --suite rollout --batch $BATCHES --steps 2000 --repeat 1 --json --out $W/f32" ;;
    f64) echo "hphjax bench --suite rollout --batch $BATCHES --steps 2000 --repeat 1 --json --out $W/f64" ;;
    prof) echo "hphjax bench --suite profile --profile-batch 4096 --steps 400 --json --out $W/prof" ;;
    id256) echo "hphjax sweep $S --grid dihedral_deg=-5:5:256 --grid carrier_z_m=-1:1:256 --thumbs 0 --json --out $W/id256" ;;
    fl64) echo "hphjax bench $S --suite map --map-grid dihedral_deg=-5:5:64 --map-grid carrier_z_m=-1:1:64 --map-floquet --no-end-to-end --repeat 1 --json --out $W/fl64" ;;
    *) return 1 ;;
  esac
}

cap_of() {
  v="CAP_$1"
  if [ -n "${!v:-}" ]; then echo "${!v}"; return; fi
  case $1 in
    grad) echo 330 ;; f32) echo 130 ;; f64) echo 160 ;; prof) echo 60 ;;
    id256) echo 160 ;; fl64) echo 250 ;; *) echo 60 ;;
  esac
}

for st in $STAGES; do
  c=$(cmd_of "$st") || { echo "unknown stage $st"; continue; }
  left=$((DEADLINE - ($(date +%s) - START)))
  cap=$(cap_of "$st")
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
  printf '{"stage": "%s", "rc": %d, "wall_s": %s, "limit_s": %d, "command": "%s"}\n' \
    "$st" "$rc" "$wall" "$lim" "$c" >> "$W/stages.jsonl"
  pack
done
echo "=== done in $(( $(date +%s) - START )) s"
pack
