#!/usr/bin/env bash
# The GPU figures of issue 19 in one go, for a machine with a GPU and Warp importable:
#
#     bash benchmarks/gpu_figures.sh REF.npz [LOGDIR] [SECONDS]
#
# REF.npz is the CPU trajectory recorded beforehand with
# `python benchmarks/device_agreement.py save REF.npz` (a GPU machine without Warp's CPU
# compiler cannot record it); `bash benchmarks/gpu_carry.sh` records it and gathers the wheels
# such a machine lacks, with a run.sh that installs them and calls this script.
# First the agreement of CUDA with the CPU; only if CUDA agrees: fish-substeps/s at 4,096-262,144
# fish (step.py), the test suite's CUDA variants of the physics tests and the CUDA launch-shape
# test (block size, persistent grid and register bound leave the bits unchanged), the launch
# shapes and register bounds at 65,536 (launch_config.py), FLOPs per fish-substep (flops.py
# --ncu), warpfish against MuJoCo Warp (gpu_peers.py, needs mujoco and mujoco_warp), ten generations
# of light_seek's GPU evolution, 1024 x 16 (gpu_evolve.py: seconds a generation) and Nsight
# Compute's sections at 65,536 fish. If CUDA does not agree: the comparison again without FMA contraction, a memcheck of a
# few substeps (compute-sanitizer) and the comparison at optimization_level 1.
# SECONDS (default 600) is the time the whole script may take: each later step runs only if
# enough of it is left, so the first figures come back from a short lease too.
# Logs of every step go to LOGDIR (default runs/gpu_figures).
ref=${1:?usage: bash benchmarks/gpu_figures.sh REF.npz [LOGDIR] [SECONDS]}
L=${2:-runs/gpu_figures}
budget=${3:-600}
mkdir -p "$L"
py=${PYTHON:-python3}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0))); }
# run LIMIT LOG CMD...: CMD with at most LIMIT s (less if less is left), its output to LOG too
run() {
  local limit=$1 log=$2; shift 2
  local l; l=$(left)
  if [ "$l" -lt 30 ]; then echo "skipped (only $l s left): $*"; return 99; fi
  [ "$l" -lt $((limit + 10)) ] && limit=$((l - 10))
  timeout "$limit" "$@" 2>&1 | tee "$L/$log"
  local rc=${PIPESTATUS[0]}
  echo "[$log: exit $rc, $((SECONDS - t0)) s]"
  return "$rc"
}
nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv 2>&1 | tee "$L/gpu.txt"
if run 120 agree.txt $py benchmarks/device_agreement.py compare "$ref" --device cuda; then
  run 80 step.txt $py benchmarks/step.py --device cuda --fish 4096 65536 262144 --no-mujoco --seconds 0.5 --rounds 1
  run 150 pytest.txt $py -m pytest -q -x -p no:cacheprovider -k "cuda or leaves_the_state_unchanged" tests/test_joint_loop.py \
    tests/test_accuracy.py tests/test_frame.py tests/test_body.py
  run 90 launch.txt $py benchmarks/launch_config.py --fish 65536 --block-dim 128 --max-blocks 0 264 \
    --max-registers 0 128 --seconds 0.5
  run 60 flops.txt $py benchmarks/flops.py --ncu --fish 4096 --substeps 100
  run 150 peers.txt $py benchmarks/gpu_peers.py --fish 65536 --seconds 0.5
  run 90 evolve.txt $py benchmarks/gpu_evolve.py --population 1024 --generations 10 --out "$L/evolve"
  run 80 sections.txt $py benchmarks/flops.py --ncu --sections --fish 65536 --substeps 10 >/dev/null
  grep -iE "registers|occupancy|local|stall|throughput|duration|hit rate" "$L/sections.txt" | head -40
else
  run 90 agree_nofuse.txt $py benchmarks/device_agreement.py compare "$ref" --device cuda --no-fuse
  run 90 memcheck.txt compute-sanitizer --tool memcheck --print-limit 20 $py benchmarks/device_agreement.py \
    compare "$ref" --device cuda --short
  run 120 agree_O1.txt $py benchmarks/device_agreement.py compare "$ref" --device cuda --opt-level 1
fi
echo "gpu_figures.sh: $((SECONDS - t0)) s"
