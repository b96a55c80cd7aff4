#!/usr/bin/env bash
# The benchmark suite of docs/PERFORMANCE.md on one GPU, in priority order, each step time-boxed so
# that one 10-minute run returns every figure it reached. Logs and JSON go to $1 (default ./bench_out).
#   bash bench/gpu_suite.sh OUT_DIR
set -uo pipefail
out="${1:-bench_out}"
mkdir -p "$out"
export PYTHONUNBUFFERED=1
run() {  # run SECONDS NAME CMD...
  local secs="$1" name="$2"
  shift 2
  echo "== $name (limit ${secs}s) $(date -u +%H:%M:%S)"
  timeout "$secs" "$@" 2>&1 | grep -v -i "import warp" | tee "$out/$name.log"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" | tee -a "$out/gpu.txt"
run 160 physics python3 bench/bench_physics.py --batches 1,64,1024,4096 --steps 50 --out "$out/physics.json"
run 120 render python3 bench/bench_render.py --batch 1 256 1024 --res 120x160 240x320 --iters 10 \
    --out "$out/render.json"
run 130 train python3 bench/bench_train.py --setting sim paper --steps 10 --warmup 2 --out "$out/train.json"
run 80 human_quality python3 bench/expert_quality.py --embodiment hand --n 64 --out "$out/human_quality.json"
run 50 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot --episodes=32 \
    --out=/tmp/bench_robot
