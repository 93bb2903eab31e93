#!/usr/bin/env bash
# The GPU figures of issue 19 in one go, for a machine with a GPU and Warp importable:
#
#     bash benchmarks/gpu_figures.sh REF.npz [LOGDIR]
#
# REF.npz is the CPU trajectory recorded beforehand with
# `python benchmarks/device_agreement.py save REF.npz` (a GPU machine without Warp's CPU
# compiler cannot record it). First the agreement of CUDA with the CPU; only if CUDA agrees:
# fish-substeps/s at 4,096-262,144 fish (step.py), FLOPs per fish-substep (flops.py --ncu), the
# test suite's CUDA variants of the physics tests, and Nsight Compute's sections at 65,536 fish.
# If CUDA does not agree: the comparison again at optimization_level 1 and in Warp's debug mode.
# Logs of every step go to LOGDIR (default runs/gpu_figures); each step has a time limit.
ref=${1:?usage: bash benchmarks/gpu_figures.sh REF.npz [LOGDIR]}
L=${2:-runs/gpu_figures}
mkdir -p "$L"
py=${PYTHON:-python3}
t0=$SECONDS
nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv 2>&1 | tee "$L/gpu.txt"
timeout 150 $py benchmarks/device_agreement.py compare "$ref" --device cuda 2>&1 | tee "$L/agree.txt"
rc=${PIPESTATUS[0]}
echo "agreement: exit $rc ($((SECONDS - t0)) s)"
if [ "$rc" = 0 ]; then
  timeout 150 $py benchmarks/step.py --device cuda --fish 4096 16384 65536 262144 --no-mujoco --seconds 0.5 --rounds 2 2>&1 | tee "$L/step.txt"
  echo "step.py done ($((SECONDS - t0)) s)"
  timeout 90 $py benchmarks/flops.py --ncu --fish 4096 --substeps 100 2>&1 | tee "$L/flops.txt"
  echo "flops.py done ($((SECONDS - t0)) s)"
  timeout 120 $py -m pytest -q -x -p no:cacheprovider -k cuda tests/test_joint_loop.py tests/test_accuracy.py \
    tests/test_frame.py tests/test_body.py 2>&1 | tail -15 | tee "$L/pytest.txt"
  echo "pytest done ($((SECONDS - t0)) s)"
  timeout 80 $py benchmarks/flops.py --ncu --sections --fish 65536 --substeps 10 2>&1 | tee "$L/sections.txt" | tail -60
else
  timeout 120 $py benchmarks/device_agreement.py compare "$ref" --device cuda --opt-level 1 2>&1 | tee "$L/agree_O1.txt"
  timeout 200 $py benchmarks/device_agreement.py compare "$ref" --device cuda --debug 2>&1 | tee "$L/agree_debug.txt"
fi
echo "gpu_figures.sh: $((SECONDS - t0)) s"
