#!/usr/bin/env bash
# The GPU targets on one device, each stage an `hphjax` CLI run as a user would type it:
#
#   smoke      a 2-vehicle, 20-step rollout (the install works; not in the default list)
#   f32        rollout throughput, float32, batch 8192, 65536, 131072     (>= 3e7 steps/s)
#   f32b       the same at batch 1 .. 32768 (the curve; not in the default list)
#   prof       op profile of the float64 step (bench --suite profile)
#   xid64      a 64 x 64 map with the designed-excitation identification (< 60 s wall); its
#              cells include the 4 x 4 grid dihedral -5:5:4 x carrier_z -1:1:4 (indices 0,
#              21, 42, 63 on each axis), compared with a CPU run of those cells
#   id256      the 256 x 256 Gamera map, thesis identification           (< 60 s wall)
#   grad       the batched spectral-radius gradient vs the forward evaluation (<= 4x)
#   f64        rollout throughput, float64, batch 1, 8192, 65536
#   split_fl   the exact map's time by stage (16 x 16: rollout, identification, orbit,
#              monodromy, host transfer, store)
#   fl256      the 256 x 256 grid with the exact multipliers (--floquet)   (< 60 s wall)
#   cmp4       the 4 x 4 cells alone, --excite and --id-repeats 4
#   split_id   the identified map's time by stage (64 x 64, one device step)
#   svdcheck   the identification's SVD (4,096 blocks of 54 x 78): XLA's default vs the
#              batched one-sided Jacobi SVD, time and agreement (experiments/gpu_svd_check.py)
#   xidsplit   the 64 x 64 --excite map's time in parts, identify_excited per cell with
#              lax.map and with vmap (experiments/gpu_xid_split.py)
#   xidvmap    its vmap part alone (256 and 1,024 cells; records from the experiment program)
#
# Default order: the targets first (id256, fl256, xid64, f32, grad, cmp4, prof), then the
# stage splits and float64 throughput, which run only if time is left.
#
# A stage cut by its limit leaves its progress lines (cells/s per chunk) in the log.
#
# Maps: the thesis's fig. 4.14 set-up (Gamera, no ground, 5 deg initial roll, 50 s), float64.
# Wall times include the compile: every stage starts with an empty JAX compilation cache.
#
#   experiments/gpu_run.sh OUT [STAGE ...]
#
# DEADLINE_S (default 560): the whole run ends by then; a stage gets min(its cap, time left)
# and is skipped with less than 30 s left. CAP_<stage>=seconds replaces a stage's cap
# (CAP_xid64=320). GPU_RUN_WORK (default /tmp/gpu_run): the working folder (a fresh one for a
# second run on the same machine: a sweep refuses an --out that already holds one). OUT
# receives log-free results: results.tar.gz (each stage's JSON, stdout, figures and small
# arrays; rebuilt after every stage), env.json, stages.jsonl (rc and wall time per stage) and
# the profile figure.
set -u
OUT=${1:?usage: gpu_run.sh OUT [STAGE ...]}
shift
STAGES=${*:-id256 fl256 xid64 f32 grad cmp4 prof split_id split_fl f64}
W=${GPU_RUN_WORK:-/tmp/gpu_run}
mkdir -p "$W/svdcheck" "$W/xidsplit"
ROOT=$(cd "$(dirname "$0")/.." && pwd)
. "$ROOT/experiments/gpu_stages.sh"

S="--preset gamera --set ground.enabled=false --set initial.roll_deg=5"
G256="--grid dihedral_deg=-5:5:256 --grid carrier_z_m=-1:1:256"
G64="--grid dihedral_deg=-5:5:64 --grid carrier_z_m=-1:1:64"
G4="--grid dihedral_deg=-5:5:4 --grid carrier_z_m=-1:1:4"

cmd_of() {  # the stage's command line
  case $1 in
    smoke) echo "hphjax bench --suite rollout --batch 2 --steps 20 --repeat 1 --json --out $W/smoke" ;;
    f32)  echo "hphjax bench --float32 --suite rollout --batch 8192 65536 131072 --steps 2000 --repeat 1 --json --out $W/f32" ;;
    f32b) echo "hphjax bench --float32 --suite rollout --batch 1 64 1024 32768 --steps 2000 --repeat 1 --json --out $W/f32b" ;;
    id256) echo "hphjax sweep $S $G256 --thumbs 0 --json --out $W/id256" ;;
    fl256) echo "hphjax sweep $S $G256 --floquet --thumbs 0 --json --out $W/fl256" ;;
    f64)  echo "hphjax bench --suite rollout --batch 1 8192 65536 --steps 2000 --repeat 1 --json --out $W/f64" ;;
    prof) echo "hphjax bench --suite profile --profile-batch 4096 --steps 400 --json --out $W/prof" ;;
    xid64) echo "hphjax sweep $S $G64 --excite --thumbs 0 --json --out $W/xid64" ;;
    cmp4) echo "hphjax sweep $S $G4 --excite --id-repeats 4 --thumbs 0 --no-plot --json --out $W/cmp4" ;;
    grad) echo "hphjax bench $S --suite grad --grad-cells 64 --repeat 2 --json --out $W/grad" ;;
    split_id) echo "hphjax bench $S --suite map --map-grid dihedral_deg=-5:5:64 --map-grid carrier_z_m=-1:1:64 --no-end-to-end --repeat 1 --json --out $W/split_id" ;;
    split_fl) echo "hphjax bench $S --suite map --map-grid dihedral_deg=-5:5:16 --map-grid carrier_z_m=-1:1:16 --map-floquet --no-end-to-end --repeat 1 --json --out $W/split_fl" ;;
    svdcheck) echo "python3 $ROOT/experiments/gpu_svd_check.py $W/svdcheck/svd_check.json" ;;
    xidsplit) echo "python3 $ROOT/experiments/gpu_xid_split.py $W/xidsplit/xid_split.json" ;;
    xidvmap) echo "env XID_PARTS=vmap XID_VMAP_MORE=1024 python3 $ROOT/experiments/gpu_xid_split.py $W/xidsplit/xid_vmap.json" ;;
    *) return 1 ;;
  esac
}

cap_of() {  # seconds a stage may take at most (enough for a map of about 2 minutes to end)
  case $1 in
    id256) echo 150 ;; fl256) echo 200 ;; xid64) echo 150 ;; f32) echo 65 ;; grad) echo 120 ;;
    cmp4) echo 60 ;; prof) echo 35 ;; f32b) echo 60 ;; f64) echo 60 ;;
    split_id) echo 100 ;; split_fl) echo 150 ;; svdcheck) echo 90 ;; xidsplit) echo 200 ;; xidvmap) echo 180 ;;
    *) echo 60 ;;
  esac
}

run_stages
