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
ROOT=$(cd "$(dirname "$0")/.." && pwd)
. "$ROOT/experiments/gpu_stages.sh"

S="--preset gamera --set ground.enabled=false --set initial.roll_deg=5"
BATCHES="1 4 16 64 256 1024 4096 16384 65536 131072"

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
  case $1 in
    grad) echo 330 ;; f32) echo 130 ;; f64) echo 160 ;; prof) echo 60 ;;
    id256) echo 160 ;; fl64) echo 250 ;; *) echo 60 ;;
  esac
}

run_stages
