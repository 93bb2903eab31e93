#!/usr/bin/env bash
# Prepare, on a machine with Warp's CPU compiler and a package index, what a GPU machine that
# has neither needs for benchmarks/gpu_figures.sh, in one ignored folder (default .whl):
#
#     bash benchmarks/gpu_carry.sh [FOLDER]
#
# - FOLDER/ref.npz: the CPU reference of device_agreement.py, recorded from this checkout;
# - FOLDER/wheels/: trimesh (the package imports it), cmaes (the cma_es strategy: learning.py and
#   gpu_evolve.py), mujoco_core and mujoco_warp (gpu_peers.py;
#   mujoco_warp 4.1.0, the last release that accepts Warp 1.19, with the mujoco_core it was
#   built against, 4.1.0: it fails on 4.2.0's model), for CPython 3.12 on x86-64
#   Linux, without their dependencies (numpy, absl-py, etils: present on the GPU machine);
# - FOLDER/run.sh: installs those wheels into /tmp/site2 and runs gpu_figures.sh with logs under
#   $OUT/gpu (or runs/gpu_figures), its time budget the first argument (default 400 s).
# Warp itself is not here (a GPU machine without it needs it carried separately).
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-.whl}
py=${PYTHON:-python3}
mkdir -p "$dir/wheels"
if [ -d .git ] && ! grep -qx "/$dir/" .git/info/exclude 2>/dev/null; then echo "/$dir/" >> .git/info/exclude; fi
plat="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64"
$py -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp $plat \
  -d "$dir/wheels" trimesh cmaes "mujoco-core==4.1.0" "mujoco-warp==4.1.0"
$py benchmarks/device_agreement.py save "$dir/ref.npz"
cat > "$dir/run.sh" <<EOF
#!/usr/bin/env bash
# made by benchmarks/gpu_carry.sh at $(git rev-parse --short HEAD) on $(date -u +%Y-%m-%d)
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 $dir/wheels/*.whl || echo "wheel install failed"
export PYTHONPATH=/tmp/site:/tmp/site2:\$PWD\${PYTHONPATH:+:\$PYTHONPATH} PYTHONUNBUFFERED=1  # /tmp/site: Warp, where ../shared/tools/device-warp installs it
git log --oneline -1 2>/dev/null
bash benchmarks/gpu_figures.sh $dir/ref.npz \${OUT:-runs}/gpu \${1:-400}
EOF
echo "gpu_carry.sh: $(du -sh "$dir" | cut -f1) in $dir (ref.npz, wheels/, run.sh); on the GPU machine: bash $dir/run.sh [SECONDS]"
