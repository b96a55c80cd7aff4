#!/usr/bin/env bash
# The GPU figures of docs/PERFORMANCE.md in two parts, each time-boxed step by step so that one
# 10-minute run returns every figure it reached. JSON goes to OUT_DIR, logs to LOG_DIR (default
# OUT_DIR; a separate one keeps OUT_DIR to the few files a result folder may hold).
#   bash bench/gpu_suite.sh OUT_DIR 0   physics, renderer and train step only (about 4 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 1   physics, renderer, train step, batched evaluation vs one env at a
#                                       time (MuJoCo C + OpenGL: needs MUJOCO_GL=egl), robot collection
#   bash bench/gpu_suite.sh OUT_DIR 3   part 0 plus the batched evaluation vs one env at a time (about
#                                       7 minutes: the headline figure of every single-GPU issue)
#   bash bench/gpu_suite.sh OUT_DIR 2   physics of the Laundry and Groceries scenes, the dataset loader on
#                                       a fresh collection (needs tensorflow-datasets and OpenCV), a
#                                       sim-default co-training run
set -uo pipefail
out="${1:-bench_out}"
part="${2:-1}"
logs="${LOG_DIR:-$out}"
mkdir -p "$out" "$logs"
export PYTHONUNBUFFERED=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
run() {  # run SECONDS NAME CMD...
  local secs="$1" name="$2"
  shift 2
  echo "== $name (limit ${secs}s) $(date -u +%H:%M:%S)"
  timeout "$secs" "$@" 2>&1 | grep -v -i "import warp" | tee "$logs/$name.log"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" | tee -a "$out/gpu.txt"
case "$part" in
  0)  # the headline figures only, in about 4 minutes (a short lease)
    run 70 physics python3 bench/bench_physics.py --batches 1,1024,4096 --steps 20 --out "$out/physics.json"
    run 60 render python3 bench/bench_render.py --batch 1 1024 --res 120x160 --iters 5 \
        --out "$out/render.json"
    run 100 train python3 bench/bench_train.py --setting sim paper --steps 5 --warmup 2 --out "$out/train.json"
    ;;
  3)  # part 0 and the evaluation speedup, in about 7 minutes
    run 70 physics python3 bench/bench_physics.py --batches 1,1024,4096 --steps 20 --out "$out/physics.json"
    run 60 render python3 bench/bench_render.py --batch 1 1024 --res 120x160 --iters 5 \
        --out "$out/render.json"
    run 100 train python3 bench/bench_train.py --setting sim paper --steps 5 --warmup 2 --out "$out/train.json"
    run 170 eval python3 bench/bench_eval.py --config=bowl.py --envs=512 --policies=2 --episode_s=10 \
        --cpu_episodes=1 --out "$out/eval.json"
    ;;
  1)  # the headline figures of every issue, in one run
    run 100 physics python3 bench/bench_physics.py --batches 1,64,1024,4096 --steps 50 --out "$out/physics.json"
    run 100 render python3 bench/bench_render.py --batch 1 256 1024 --res 120x160 240x320 --iters 10 \
        --out "$out/render.json"
    run 110 train python3 bench/bench_train.py --setting sim paper --steps 10 --warmup 2 --out "$out/train.json"
    run 170 eval python3 bench/bench_eval.py --config=bowl.py --envs=512 --policies=2 --episode_s=10 \
        --cpu_episodes=1 --out "$out/eval.json"
    run 60 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot --episodes=32 \
        --out=/tmp/bench_robot
    ;;
  2)  # the two bimanual scenes' physics, the loader on a fresh collection, a co-training run
    run 110 physics_tasks python3 bench/bench_physics.py --scenes laundry,groceries --batches 1,1024,4096 \
        --steps 20 --out "$out/physics_tasks.json"
    run 100 collect_small python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=16 --config.collect.batch=16 --config.env.episode_s=10 --out=/tmp/bench_loader_raw
    run 80 loader python3 bench/bench_loader.py --robot /tmp/bench_loader_raw --batch 64 --steps 30 \
        --out "$out/loader.json"
    run 250 cotrain python3 -m experiments.cotrain --config=bowl.py --workdir=/tmp/bench_cotrain \
        --config.train.steps=3000 --config.train.checkpoint_every=1000
    cp /tmp/bench_cotrain/metrics.jsonl "$out/cotrain_metrics.jsonl" 2>/dev/null || true
    ;;
  *) echo "part $part: expected 0, 1, 2 or 3" >&2; exit 2 ;;
esac
