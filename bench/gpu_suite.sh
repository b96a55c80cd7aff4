#!/usr/bin/env bash
# The GPU figures of docs/PERFORMANCE.md in parts that each fit one 10-minute command, each step
# time-boxed so that a run returns every figure it reached. JSON goes to OUT_DIR, logs to LOG_DIR
# (default OUT_DIR; a separate one keeps OUT_DIR to the few files a result folder may hold).
# Time boxes from one H100 (2026-12-15): physics compiles in about 20 s per batch size, the
# renderer at batch 1024 took more than 150 s to compile, the sim-default train step 127 s. One
# H200 (later that day): each physics row at 4096 took about 55 s on a fresh machine (26 s of
# compile), the profiled physics run more than 45 s, the renderer in chunks of 32 compiled in 7 s.
# bench_physics.py rewrites its JSON after every row, so a box that ends keeps the rows it reached.
# One H100 (2026-12-21): the physics row at 4096 compiled in 39 s and finished inside 150 s with
# the MuJoCo C baseline; the same at 1024 was not done after 135 s, and every contact kept at 4096
# was still compiling after 150 s, so those get the longer boxes below.
# Wheels for the GPU machine (git-ignored, cp312, built by `bash bench/device_wheels.sh`), in four
# folders so that each call carries under 64 MiB: .wheels (jax's companions, mujoco, mjx without
# its test models, flax, optax, orbax, h5py, tqdm...: 24 MB; orbax runs without uvloop),
# .wheels_orbax (tensorstore as an xz-packed unzipped wheel, 16 MB: checkpoints, co-training;
# unpacked with `tar xJf` into the --target folder), .wheels_tfds (tensorflow-datasets,
# array-record and their small dependencies, 16 MB: parts 4, 15, 20, 21), .wheels_gl (PyOpenGL,
# 3 MB: MuJoCo's renderer, the evaluation's one-at-a-time baseline in parts 1, 12, 14, 17, 19).
# Every part carries .wheels and .gl (MuJoCo's GL loaders) and what it needs of the others; the
# command installs every carried folder's wheels with pip --no-deps --target, unpacks the rest.
# One H200 (2026-12-21, evening): the evaluation at E x P = 1024 as two programs per period
# compiled in 37 s (cameras and networks) and 49 s (physics) and ran its second 10 s episode in
# 9 s; part 9 took 6 minutes, part 5 6.3 minutes, part 4's collection of 16 episodes 213 s.
#   bash bench/gpu_suite.sh OUT_DIR 0   physics at 4096 environments, renderer at batch 1024 and
#                                       256, 120x160 and 240x320, in chunks of 32, the physics
#                                       kernels profiled, then physics at 1024 (about 10 minutes:
#                                       issue 2's headline figures on an H100)
#   bash bench/gpu_suite.sh OUT_DIR 3   the train step at the paper's setting, then profiled, its
#                                       kernels summed (about 9 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 1   batched evaluation vs one env at a time (MuJoCo C + OpenGL:
#                                       needs MUJOCO_GL=egl), the baselines first (about 9 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 2   physics of the Laundry and Groceries scenes (Groceries at
#                                       4096 also with every contact kept), a sim-default
#                                       co-training run (about 10 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 4   a sim-default collection of 32 episodes (demos/min),
#                                       with and without the frames' threaded deflate, then the
#                                       dataset loader on 2 of them (needs tensorflow-datasets: the
#                                       .wheels_tfds set below; about 9 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 5   the sim-default train step profiled (trace under LOG_DIR/profile),
#                                       then with frozen-BN instead of GroupNorm (about 8 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 6   physics at 4096 with every contact kept ("nocap") against
#                                       the 24 deepest, the physics step profiled, renderer at
#                                       batch 1024 in chunks of 32 at both resolutions, the
#                                       sim-default train step profiled (about 9 minutes; one
#                                       lease's worth)
#   bash bench/gpu_suite.sh OUT_DIR 7   physics at 4096 with the contact cap and without, the
#                                       sim-default train step and the physics step profiled (about
#                                       8.5 minutes, for a device budget near its end; the H200
#                                       figures of 2026-12-15 came from an earlier short part)
#   bash bench/gpu_suite.sh OUT_DIR 8   the experts' act against the physics at batch 4096 over
#                                       500 control steps, bowl, Laundry, Groceries (about 8 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 9   what might lift physics at 4096 to the target: fewer solver
#                                       iterations, a looser tolerance, XLA command buffers for the
#                                       solver's loops, 8192 environments; the renderer's compile at
#                                       chunks of 8, 16, 32 (about 9 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 10  the train step with flax's GroupNorm, then robot collection
#                                       (demos/min; about 7 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 11  the tolerance variant of part 9, physics at batch 1 and 64,
#                                       the train step with flax's GroupNorm (about 7.5 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 12  on an H100: the evaluation at E x P = 1024 against both
#                                       baselines, physics at 1024 with and without XLA command
#                                       buffers, the renderer at batch 1, physics at 4096 with
#                                       fewer iterations (about 9 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 13  on an H100, for a nearly spent device budget: physics at
#                                       4096 with the scenes' tolerance, then with MuJoCo's 1e-8
#                                       (about 4 minutes; measured on 2026-12-22)
#   bash bench/gpu_suite.sh OUT_DIR 14  the evaluation at E x P = 1024 with XLA command buffers for
#                                       the loops (about 4 minutes; after part 12, if its physics at
#                                       1024 gained from them)
#   bash bench/gpu_suite.sh OUT_DIR 15  one lease in three calls, first: the renderer at batch 1 (both
#                                       resolutions), a sim-default robot collection of 64 episodes
#                                       in batches of 32 (demos/min, the second batch without
#                                       compile), the loader on 2 of them, the robot dataset's build
#                                       rate (needs .wheels_tfds; about 8.5 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 16  second: the train step at the paper's setting, the Laundry
#                                       and Groceries physics at 1024 and 4096 (about 8.5 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 17  third: the evaluation at E x P = 1024 against both baselines,
#                                       then the paper-setting step profiled (its compile a cache
#                                       hit on the machine of part 16) and its kernels summed
#                                       (about 7.5 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 18  why the collection's camera program compiles for minutes on
#                                       an H100 (2026-12-23): the program and seven variants of
#                                       it, each in its own process and 60 s box
#                                       (bench_collect_render.py; about 8.5 minutes), the
#                                       collection's program's HLO (collect_render_hlo.tar.gz)
#   bash bench/gpu_suite.sh OUT_DIR 19  the evaluation at E x P = 1024 against both baselines on
#                                       an H100, then the Groceries physics at 1024 and 4096
#                                       (at most 10.8 minutes: run it with SUITE_S; what part
#                                       18's lease runs second)
#   bash bench/gpu_suite.sh OUT_DIR 20  issue 3 on the GPU host: a sim-default robot collection of
#                                       32 episodes, the loader on 2 of them with threads and with
#                                       4, 8 and 12 worker processes, then with the overlay drawn
#                                       on the device, then the build of all 32 with the
#                                       compressing threads (needs .wheels_tfds; at most 10 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 21  a whole Table I in one sitting (bowl.py:quick): 64 robot
#                                       and 64 human episodes collected and built, ACT, MimicPlay,
#                                       EgoMimic without and with human data trained at once, all
#                                       four evaluated in both scenes, then on 45 of the scenes
#                                       they were trained on and 45 new placements drawn like
#                                       them (seed 1); one 540 s box a call
#                                       (SWEEP_BOX=seconds for a last, shorter call), run again on
#                                       the same warm machine to resume (needs every wheel folder
#                                       but .wheels_gl); the reports, logs and videos come back as
#                                       sweep_quick.tar.gz; QUICK_FLAGS="--config.train.steps=N"
#                                       (any sweep flags) trains longer, or resumes finished runs
#                                       to N; QUICK_METHODS, QUICK_PARALLEL and QUICK_SCENES
#                                       (default,new) replace the sweep's, QUICK_CONFIG
#                                       (laundry.py:quick...) its config (laundry: evaluated
#                                       with the training and the held-out shirt colors,
#                                       QUICK_SHIRT_COLORS=train,heldout unless set). On an H200
#                                       (2026-12-24) 1,562 s of commands in 3 calls with the
#                                       compiles ahead at normal priority (about 1,300 s in 3
#                                       calls before them); ACT and EgoMimic to 10000 steps
#                                       (QUICK_METHODS=act,egomimic QUICK_PARALLEL=2, one H200,
#                                       2026-12-25): 1,532 s in 3 calls, SUITE_S on each;
#                                       MimicPlay and EgoMimic w/o human the same way, 1,624 s
#   bash bench/gpu_suite.sh OUT_DIR 22  part 20 for a nearly spent device budget: 16 episodes, the
#                                       loader with threads and with 4 and 8 worker processes,
#                                       again with the overlay drawn on the device, the build of
#                                       the 16 (needs .wheels_tfds; about 8 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 23  the loader alone for the last 5 minutes of a budget: 2
#                                       sim-default episodes collected at batch 2, the loader on
#                                       them with the overlay drawn on the device, with 8 threads
#                                       and with 4, 8 and 12 worker processes (needs .wheels_tfds;
#                                       about 5 minutes)
#   bash bench/gpu_suite.sh OUT_DIR 24  the new-scene test in one sitting (bowl.py:quick): human
#                                       recordings made in the new scene, EgoMimic with and
#                                       without them evaluated in both scenes; like part 21, a
#                                       540 s box a call, run again to resume (about 1,200 s of
#                                       commands expected, not yet measured)
#   bash bench/gpu_suite.sh OUT_DIR 25  Table II in one sitting (bowl.py:quick): EgoMimic, w/o line,
#                                       w/o line and mask, w/o action normalization trained at
#                                       once and evaluated in both scenes, on their training
#                                       scenes and on new placements; as part 21 (about 1,500 s
#                                       of commands expected, not yet measured; QUICK_PARALLEL,
#                                       QUICK_FLAGS and QUICK_SCENES as there: QUICK_SCENES=default
#                                       leaves the new scene out, about 100 s of a sitting)
#   bash bench/gpu_suite.sh OUT_DIR 26  the loader as a co-training reads it: 2 sim-default robot
#                                       episodes and 4 human recordings collected, a robot and a
#                                       hand source read side by side with the overlay drawn on
#                                       the device, with threads and with 4 and 8 worker
#                                       processes each (needs .wheels_tfds and OpenCV; the
#                                       collections run at once, COLLECT_S each, 300 s unless
#                                       set; HAND_FALLBACK: recordings made elsewhere, read if
#                                       none were made here; about 7 minutes; one H100,
#                                       2026-12-24: 9,778 samples/s with 8 processes each)
#   bash bench/gpu_suite.sh OUT_DIR 27  the human recorder on the GPU: its programs compiled each in
#                                       its own process, 8 at once (bench_record_compile.py; the
#                                       HLO of the frames' program at 2 frames per map step kept
#                                       as record_compile_hlo.tar.gz), a sim-default human
#                                       collection of 4 recordings (recordings/min), then the
#                                       Groceries physics at 4096 (about 7 minutes on one H100,
#                                       2026-12-24; run it with SUITE_S)
#   bash bench/gpu_suite.sh OUT_DIR 28  does a GPU collection repeat: 8 bowl.py:quick robot
#                                       episodes collected twice in fresh processes with empty
#                                       compile caches, as configured (collect.deterministic: the
#                                       programs compiled with XLA's deterministic ops) and
#                                       without them, 4 at once, each run compared file by file
#                                       and its digests against an earlier sitting's JSON where
#                                       there is one (REPEAT_AGAINST; bench/collect_repeat.py).
#                                       One H200, 2026-12-25, before collect.deterministic: 309 s
#                                       for 6 runs; the plain runs differed, the process-wide
#                                       flag's repeated at 4% more time. Another sitting: 216 s;
#                                       the default repeated (6% more time), the plain did not
#   bash bench/gpu_suite.sh OUT_DIR 29  the scaling comparison at quick scale in one sitting: 64
#                                       robot and 64 human bowl.py:quick episodes collected side
#                                       by side, then experiments.scaling: ACT on 0.85 h of robot
#                                       data against EgoMimic on 0.57 h robot + 0 and 0.28 h human
#                                       (the paper's 3 h against 2 + 1 h, scaled to what a sitting
#                                       collects; SCALING_ROBOT_H, SCALING_EXTRA_H, SCALING_HUMAN_H
#                                       replace them), the three trained at once, evaluated on the
#                                       grid and on 45 placements drawn like the collection's;
#                                       QUICK_FLAGS as part 21 (--config.train.steps=10000); runs
#                                       again to resume; results as scaling.tar.gz. One H200,
#                                       2026-12-25, at 2000 steps, two calls: collections 169 s
#                                       (robot) beside 133 s (human), the three builds at once
#                                       204 s, trainings at once 174-277 s (21.4, 21.4 and 19.0
#                                       steps/s), the grid's evaluation (135 episodes at once)
#                                       at 10 of its 40 s 92 s after its start, compile included,
#                                       when the budget ended. At 10000 steps about 1,150 s of
#                                       commands expected (trainings about 530 s). One H200 with
#                                       slower host cores, 2026-12-25, 10000 steps, three calls:
#                                       collections 230 s beside 164 s, builds 216 s and a cut
#                                       one redone alone in 320 s, the trainings' compiles 250 s
#                                       (now overlapped with the builds), 17.5, 17.5 and 9.6
#                                       steps/s; stopped at 1,606 steps. Later that day, detached,
#                                       the compiles beside the collections (robot 304 s, human
#                                       213 s), builds with reading workers 68, 175 and 248 s,
#                                       19.4, 18.4 and 9.9 steps/s (the budget ended in them).
#                                       About 1,500 s of commands in all. Best run detached
#                                       (bench/part29_call.sh, the same command in each call:
#                                       started once by bench/detached.sh, then followed by each
#                                       call to its limit) with SWEEP_BOX=2400 COLLECT_S=600
#                                       (the robot collection took 304 s of the default 330),
#                                       so that the trainings are not stopped and resumed at
#                                       every call's end. SCALING_ONLY=act,egomimic_no_human in
#                                       one sitting and SCALING_ONLY=egomimic in another split it
#                                       in two of about 900 s each (experiments.scaling --only;
#                                       the table from both folders with --merge)
#   bash bench/gpu_suite.sh OUT_DIR 30  the evaluation's price of repeating: part 1's batched
#                                       program (E x P = 512 x 2, 10 s episodes, no baselines)
#                                       with XLA's deterministic ops (the default since
#                                       2026-12-25) and without, each in its own process and
#                                       compile cache, each run's two episodes compared (does it
#                                       repeat). One H200, 2026-12-25: 707 robot-s/s with them
#                                       (repeated), 1,162 without (did not); the second run
#                                       needs a box over 245 s or its first run's cache
#   bash bench/gpu_suite.sh OUT_DIR 31  part 28 for the human recorder: 4 bowl.py:quick
#                                       recordings twice per variant (as configured, without
#                                       deterministic ops), 4 at once, every file of each
#                                       recording compared byte for byte (the sittings' 11.48 and
#                                       11.38 points per recording of one seed). One H200,
#                                       2026-12-25: 4 runs in 111 s, the default's 28 files the
#                                       same, 18 of the plain runs' differing
# The second H100 lease of 2026-12-21: the evaluation program at E x P = 1024 did not finish its
# first episode in 450 s (XLA: a very slow compile of a loop_minimum_fusion), the profiled train
# step not in 190 s, the robot collection not in 90 s: their boxes are longer now, each its own
# part, and the evaluation compiles its cameras-and-networks half apart from its physics half.
# Compiled programs are kept in JAX's persistent cache (JAX_COMPILATION_CACHE_DIR, default
# /tmp/egomimic_jax_cache), so a part run again on a warm machine skips what an earlier box
# compiled; gpu.txt records how many entries the cache held at the start (compile times read from
# a run that started with entries may be cache hits).
set -uo pipefail
SUITE_START=$(date +%s)
out="${1:-bench_out}"
part="${2:-1}"
logs="${LOG_DIR:-$out}"
mkdir -p "$out" "$logs"
export PYTHONUNBUFFERED=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
export JAX_COMPILATION_CACHE_DIR="${JAX_COMPILATION_CACHE_DIR:-/tmp/egomimic_jax_cache}"
mkdir -p "$JAX_COMPILATION_CACHE_DIR"
run() {  # run SECONDS NAME CMD...; SUITE_S=N: no box ends later than N s after the suite's start
  # (the suite's, not the call's: on a fresh machine the wheels' install before it took about 50 s
  # and a call of 600 s with SUITE_S=560 ran out before its tarball, one H200, 2026-12-25);
  # SUITE_END=EPOCH_SECONDS instead: none later than that time, so a call can set it before its
  # install (`export SUITE_END=$(($(date +%s) + 570))`). At the box's end the step gets SIGTERM
  # (all of its processes: timeout signals its process group) and STOP_S s (30 unless set) to
  # save and exit before SIGKILL; whatever is left of its group then is killed too. Its output
  # goes to NAME.log, not through a pipe: a pipe stays open while any process holding it lives,
  # and a call cut by the device's limit lost what the pipe's grep had buffered (the whole log of
  # a scaling step, one H200, 2026-12-25); NAME.log is there even when a call is cut.
  local secs="$1" name="$2"
  shift 2
  local end="" stop="${STOP_S:-30}"
  [ -n "${SUITE_S:-}" ] && end=$((SUITE_START + SUITE_S))
  [ -n "${SUITE_END:-}" ] && end=$SUITE_END
  if [ -n "$end" ]; then  # 20 s kept for the reports' tarball, STOP_S for the step's stop
    local left=$((end - $(date +%s) - 20 - stop))
    [ "$left" -lt "$secs" ] && secs=$left
    [ "$secs" -lt 5 ] && { echo "== $name skipped: the suite's time (SUITE_S, SUITE_END) spent"
                            return 124; }
  fi
  echo "== $name (limit ${secs}s) $(date -u +%H:%M:%S)"
  local log="$logs/$name.log" rc
  timeout -k "$stop" "$secs" "$@" > "$log.part" 2>&1 &
  local pid=$!
  wait "$pid"
  rc=$?
  kill -KILL -- "-$pid" 2> /dev/null  # timeout's process group: what the step left running
  grep -v -i "import warp" "$log.part" > "$log"
  rm -f "$log.part"
  cat "$log"
  return "$rc"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" | tee -a "$out/gpu.txt"
python3 -c "
import importlib
for m in ('cv2', 'h5py', 'tensorstore', 'orbax.checkpoint', 'tensorflow_datasets', 'matplotlib'):
  try:
    print(m, getattr(importlib.import_module(m), '__version__', '?'), end='; ')
  except ImportError as e:
    print(m, 'MISSING', end='; ')
print()" 2>&1 | tail -1 | tee -a "$out/gpu.txt"
entries=$(ls "$JAX_COMPILATION_CACHE_DIR" | wc -l)
echo "compile cache $JAX_COMPILATION_CACHE_DIR: $entries entries at start" | tee -a "$out/gpu.txt"
eval_1024() {  # eval_1024 SECONDS NAME [PREFIX...]: issue 5's evaluation at E x P = 512 x 2, 10 s
  # episodes, both one-at-a-time baselines first, into NAME.json; PREFIX (env XLA_FLAGS=...) runs it
  local secs="$1" name="$2"
  shift 2
  run "$secs" "$name" "$@" python3 bench/bench_eval.py --config=bowl.py --envs=512 --policies=2 \
      --episode_s=10 --cpu_episodes=1 --render_chunk 8 --programs split --out "$out/$name.json"
}
loader_and_build() {  # loader_and_build LOADER_SECONDS DEVICE_SECONDS BUILD_SECONDS
  # [BENCH_LOADER_ARGS...]: the loader on the first 2 episodes of /tmp/bench_robot, the same with
  # the overlay drawn on the device (threads, 8 processes), then the build of all of them
  local loader_secs="$1" device_secs="$2" build_secs="$3"
  shift 3
  if [ ! -f /tmp/bench_robot/episode_000001.hdf5 ]; then
    echo "no two finished episodes: the loader and the build are skipped" | tee -a "$logs/loader.log"
    return
  fi
  mkdir -p /tmp/bench_loader_raw
  ln -sf /tmp/bench_robot/calibration.json /tmp/bench_robot/episode_00000[01].hdf5 \
      /tmp/bench_loader_raw/
  run "$loader_secs" loader python3 bench/bench_loader.py --robot /tmp/bench_loader_raw \
      --batch 64 --steps 30 "$@" --out "$out/loader.json"
  run "$device_secs" loader_device python3 bench/bench_loader.py --robot /tmp/bench_loader_raw \
      --batch 64 --steps 30 --overlay_on device --workers 0 --processes 8 --overlay_hw "" \
      --out "$out/loader_device.json"
  run "$build_secs" build_robot python3 -m data_pipelines.build --config=bowl.py \
      --robot=/tmp/bench_robot --out=/tmp/bench_tfds
}
quick_results() {  # quick_results SWEEP_DIR DATA_DIR TARBALL: the sweep's reports, logs, plots
  # and videos and the datasets' small JSON files, without checkpoints or recordings
  (cd / && { find "${1#/}" -name checkpoints -prune -o -type f \( -name "*.md" -o -name "*.json" \
      -o -name "*.csv" -o -name "*.png" -o -name "*.jsonl" -o -name "*.log" -o -name "*.mp4" \) \
      -size -4096k -print; find "${2#/}" -maxdepth 6 -type f \( -name "*.json" -o -name "*.log" \) \
      -size -1024k; } 2>/dev/null |
      tar czf "$3" -T -) && ls -la "$3"
}
collect_both() {  # collect_both BOX NAME CONFIG ROBOT_OUT HAND_OUT "ROBOT FLAGS" "HAND FLAGS":
  # the robot and the human collection at once, each in BOX s and under half of the card's memory
  # (two JAX processes on one card: the second one's cuBLAS and cuSolver handles find none left
  # otherwise, one H100, 2026-12-24; COLLECT_MEM replaces the .45, to leave room beside them);
  # logs NAME_robot.log and NAME_hand.log; HAND_OUT "": the robot collection alone
  XLA_PYTHON_CLIENT_MEM_FRACTION=${COLLECT_MEM:-.45} run "$1" "$2_robot" \
      python3 -m experiments.collect --config="$3" --embodiment=robot $6 --out="$4" > /dev/null &
  local robot=$! hand="" hand_log=""
  if [ -n "$5" ]; then
    XLA_PYTHON_CLIENT_MEM_FRACTION=${COLLECT_MEM:-.45} run "$1" "$2_hand" \
        python3 -m experiments.collect --config="$3" --embodiment=hand $7 --out="$5" > /dev/null &
    hand=$! hand_log="$logs/$2_hand.log"
  fi
  wait "$robot" $hand  # these only: a caller may have its own job beside them
  tail -n 3 "$logs/$2_robot.log" $hand_log
}
off_grid() {  # off_grid collected|random CONFIG METHODS TAG: a quick sweep's runs of METHODS
  # (comma list) on the 45 first scenes they were trained on (the collection's seed: do they fit
  # their data) or on 45 new placements drawn like the collection's (seed 1), once the sweep's
  # default-scene evaluation is done; reports in /tmp/sweep_quick/eval_<layout><TAG>
  local layout=$1 seed=0 box=240 dir=/tmp/sweep_quick/eval_$1$4
  [ "$layout" = random ] && seed=1 box=200
  local runs; runs=$(echo "$3" | tr , '\n' | sed 's|^|/tmp/sweep_quick/runs/|; s|$|_config_s0|' |
                     paste -sd, -)
  [ -f /tmp/sweep_quick/eval_default/summary.json ] && [ ! -f $dir/summary.json ] &&
    run $box "eval_$1$4" python3 -m experiments.evaluate --config="$2" --layout=$layout \
        --seed=$seed --episodes=45 --checkpoints="$runs" --out=$dir
}
all_columns() {  # all_columns TASK TAG OUT: Table I/II over the grid in both scenes, the
  # training scenes and the new placements, from whichever of the evaluations exist
  local cols=() d=/tmp/sweep_quick
  [ -f $d/eval_default/summary.json ] && cols+=("--columns=$1 (default):$d/eval_default")
  [ -f $d/eval_new/summary.json ] && cols+=("--columns=$1 (new):$d/eval_new")
  [ -f $d/eval_default_heldout_colors/summary.json ] &&  # laundry's unseen shirt colors
    cols+=("--columns=$1 (unseen shirt colors):$d/eval_default_heldout_colors")
  [ -f $d/eval_collected$2/summary.json ] &&
    cols+=("--columns=$1 (training scenes):$d/eval_collected$2")
  [ -f $d/eval_random$2/summary.json ] && cols+=("--columns=$1 (new placements):$d/eval_random$2")
  [ ${#cols[@]} -gt 0 ] && run 60 tables$2 python3 -m experiments.tables "${cols[@]}" --out="$3"
}
cmdbuf=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL  # the loops as CUDA graphs too
case "$part" in
  0)  # issue 2's headline figures: physics at 4096, the renderer in chunks, the profile, then 1024
    run 100 physics python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --out "$out/physics.json"
    run 150 render python3 bench/bench_render.py --batch 1024 256 --res 120x160 240x320 --iters 5 \
        --chunk 32 --out "$out/render_c32.json"
    run 90 physics_profile python3 bench/bench_physics.py --batches 4096 --steps 4 \
        --profile "$logs/physics_profile"
    run 30 physics_kernels python3 bench/trace_summary.py "$logs/physics_profile" --steps 12 \
        --out "$out/physics_kernels.json"
    run 180 physics_1024 python3 bench/bench_physics.py --batches 1024 --steps 20 \
        --out "$out/physics_1024.json"
    ;;
  3)  # issue 4's train step at the paper's setting, then the same profiled (a cache hit) and
      # its kernels summed: where the paper-setting step's time goes
    run 300 train_paper python3 bench/bench_train.py --setting paper --steps 5 --warmup 2 \
        --out "$out/train_paper.json"
    run 190 train_paper_profile python3 bench/bench_train.py --setting paper --steps 3 --warmup 2 \
        --profile "$logs/profile_paper" --out "$out/train_paper_profile.json"
    run 40 train_paper_kernels python3 bench/trace_summary.py "$logs/profile_paper" --steps 3 \
        --out "$out/train_paper_kernels.json"
    ;;
  1)  # issue 5's evaluation speedup (one-at-a-time baselines first, then the batched program as
      # two programs per period, each compile timed; the optimized HLO of the cameras-and-networks
      # program is dumped under LOG_DIR/xla_eval, to find a fusion that compiles slowly)
    eval_1024 545 eval env XLA_FLAGS="--xla_dump_to=$logs/xla_eval --xla_dump_hlo_module_re=.*_infer.*"
    ;;
  2)  # the two bimanual scenes' physics, a sim-default co-training run
    run 200 physics_tasks python3 bench/bench_physics.py --scenes laundry,groceries --batches 1,1024,4096 \
        --steps 20 --out "$out/physics_tasks.json"
    run 80 physics_groceries_nocap python3 bench/bench_physics.py --scenes groceries --batches 4096 \
        --steps 20 --opt nocap:max_contact_points=-1 --out "$out/physics_groceries_nocap.json"
    run 280 cotrain python3 -m experiments.cotrain --config=bowl.py --workdir=/tmp/bench_cotrain \
        --config.train.steps=3000 --config.train.checkpoint_every=1000
    cp /tmp/bench_cotrain/metrics.jsonl "$out/cotrain_metrics.jsonl" 2>/dev/null || true
    ;;
  4)  # demos/min of a sim-default collection (40 s episodes, batch 32), frames deflated by one
      # thread per core; the dataset loader on 2 of its episodes (4,000 records); then the same
      # collection with the frames deflated inline by HDF5 (its programs are cache hits)
    run 260 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=32 --out=/tmp/bench_robot
    du -sh /tmp/bench_robot | tee -a "$logs/collect_robot.log"
    mkdir -p /tmp/bench_loader_raw
    ln -sf /tmp/bench_robot/calibration.json /tmp/bench_robot/episode_00000[01].hdf5 \
        /tmp/bench_loader_raw/
    run 140 loader python3 bench/bench_loader.py --robot /tmp/bench_loader_raw --batch 64 --steps 30 \
        --out "$out/loader.json"
    run 140 collect_robot_inline python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=32 --config.collect.write_threads=1 --out=/tmp/bench_robot_inline
    ;;
  5)  # where the sim-default train step's time goes: a profiled step, then no GroupNorm
    run 270 train_profile python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --profile "$logs/profile" --out "$out/train_profile.json"
    run 20 train_kernels python3 bench/trace_summary.py "$logs/profile" --steps 5 \
        --out "$out/train_kernels.json"
    run 240 train_frozen_bn python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --set model.backbone_norm=frozen_bn --out "$out/train_frozen_bn.json"
    ;;
  6)  # the most per lease when starts are scarce: the cap's gain, both profiles, the renderer
    run 180 physics_opts python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt nocap:max_contact_points=-1 --out "$out/physics_opts.json"
    run 90 physics_profile python3 bench/bench_physics.py --batches 4096 --steps 4 \
        --profile "$logs/physics_profile"
    run 15 physics_kernels python3 bench/trace_summary.py "$logs/physics_profile" --steps 12 \
        --out "$out/physics_kernels.json"
    run 80 render_c32 python3 bench/bench_render.py --batch 1024 --res 120x160 240x320 --iters 5 \
        --chunk 32 --out "$out/render_c32.json"
    run 170 train_profile python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --profile "$logs/profile" --out "$out/train_profile.json"
    run 20 train_kernels python3 bench/trace_summary.py "$logs/profile" --steps 5 \
        --out "$out/train_kernels.json"
    ;;
  7)  # about 8.5 minutes: the capped scene against all contacts, both profiles
    run 200 physics_opts python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt nocap:max_contact_points=-1 --out "$out/physics_opts.json"
    run 190 train_profile python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --profile "$logs/profile" --out "$out/train_profile.json"
    run 20 train_kernels python3 bench/trace_summary.py "$logs/profile" --steps 5 \
        --out "$out/train_kernels.json"
    run 80 physics_profile python3 bench/bench_physics.py --batches 4096 --steps 4 \
        --profile "$logs/physics_profile"
    run 15 physics_kernels python3 bench/trace_summary.py "$logs/physics_profile" --steps 12 \
        --out "$out/physics_kernels.json"
    ;;
  8)  # the experts' share of a demonstration at GPU batch sizes (about 8 minutes)
    run 200 expert_bowl python3 bench/bench_expert.py --tasks bowl --batch 4096 --steps 500 \
        --repeats 1 --out "$out/expert_bowl.json"
    run 160 expert_laundry python3 bench/bench_expert.py --tasks laundry --batch 4096 --steps 500 \
        --repeats 1 --parts act,both --out "$out/expert_laundry.json"
    run 160 expert_groceries python3 bench/bench_expert.py --tasks groceries --batch 4096 \
        --steps 500 --repeats 1 --parts act,both --out "$out/expert_groceries.json"
    ;;
  9)  # levers for the physics at 4096 (the H100 profile: the solver's loops, many small kernels)
    run 220 physics_solver python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt it4:iterations=4,ls_iterations=4 --opt ls4:ls_iterations=4 --opt tol6:tolerance=1e-6 \
        --out "$out/physics_solver.json"
    run 100 physics_cmdbuf env XLA_FLAGS="$cmdbuf" \
        python3 bench/bench_physics.py --batches 4096 --steps 20 --out "$out/physics_cmdbuf.json"
    run 110 physics_8192 python3 bench/bench_physics.py --batches 8192 --steps 20 \
        --out "$out/physics_8192.json"
    run 90 render_chunks python3 bench/bench_render.py --batch 256 --res 240x320 --iters 3 \
        --chunk 8 16 32 --out "$out/render_chunks.json"
    ;;
  10)  # flax's GroupNorm as the reference for models/resnet.ChannelGroupNorm, then demos/min
    run 240 train_group_flax python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --set model.backbone_norm=group_flax --out "$out/train_group_flax.json"
    run 300 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=64 --out=/tmp/bench_robot
    ;;
  11)  # what part 9 and part 3 left: the tolerance variant, physics at batch 1 and 64, then flax's
       # GroupNorm in the train step (about 7.5 minutes)
    run 90 physics_tol6 python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt tol6:tolerance=1e-6 --out "$out/physics_tol6.json"
    run 110 physics_small python3 bench/bench_physics.py --batches 1,64 --steps 20 \
        --out "$out/physics_small.json"
    run 240 train_group_flax python3 bench/bench_train.py --setting sim --steps 5 --warmup 2 \
        --set model.backbone_norm=group_flax --out "$out/train_group_flax.json"
    ;;
  12)  # what an H100 still lacks: the evaluation speedup at E x P = 1024 (physics-bound there), the
       # physics at 1024 with XLA command buffers (4,687 kernels a control step at 1024
       # environments in 16 ms, about 3.4 us each: launch-bound, where at 4096 buffers gained
       # nothing), the renderer at batch 1, fewer iterations at 4096 (about 9 minutes)
    eval_1024 200 eval
    run 90 physics_1024 python3 bench/bench_physics.py --batches 1024 --steps 20 \
        --out "$out/physics_1024.json"
    run 90 physics_1024_cmdbuf env XLA_FLAGS="$cmdbuf" python3 bench/bench_physics.py \
        --batches 1024 --steps 20 --out "$out/physics_1024_cmdbuf.json"
    run 50 render_b1 python3 bench/bench_render.py --batch 1 --res 120x160 240x320 --iters 10 \
        --out "$out/render_b1.json"
    run 120 physics_it4 python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt it4:iterations=4,ls_iterations=4 --out "$out/physics_it4.json"
    ;;
  13)  # issue 2's physics target on the card it names, in the fewest seconds: the scene as it is
       # and with the tolerance before 2026-12-22 (bench_physics.py rewrites its JSON per row)
    run 200 physics_tol python3 bench/bench_physics.py --batches 4096 --steps 20 \
        --opt tol8:tolerance=1e-8 --out "$out/physics_tol.json"
    ;;
  14)  # the evaluation at E x P = 1024 with the loops in XLA command buffers (CUDA graphs)
    eval_1024 240 eval_cmdbuf env XLA_FLAGS="$cmdbuf"
    ;;
  15)  # issues 2 and 3 on the GPU: renderer at batch 1, collection demos/min, the loader
    run 50 render_b1 python3 bench/bench_render.py --batch 1 --res 120x160 240x320 --iters 10 \
        --out "$out/render_b1.json"
    run 230 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=64 --out=/tmp/bench_robot
    du -sh /tmp/bench_robot | tee -a "$logs/collect_robot.log"
    ls /tmp/bench_robot | grep -c hdf5 | tee -a "$logs/collect_robot.log"
    loader_and_build 140 90 90
    ;;
  16)  # issue 4's paper-setting step, issue 7's scenes on the GPU
    run 300 train_paper python3 bench/bench_train.py --setting paper --steps 5 --warmup 2 \
        --out "$out/train_paper.json"
    run 190 physics_tasks python3 bench/bench_physics.py --scenes laundry,groceries \
        --batches 1024,4096 --steps 20 --out "$out/physics_tasks.json"
    ;;
  17)  # issue 5's evaluation speedup on an H100, then where the paper-setting step's time goes
    eval_1024 220 eval
    run 170 train_paper_profile python3 bench/bench_train.py --setting paper --steps 3 --warmup 2 \
        --profile "$logs/profile_paper" --out "$out/train_paper_profile.json"
    run 40 train_paper_kernels python3 bench/trace_summary.py "$logs/profile_paper" --steps 3 \
        --out "$out/train_paper_kernels.json"
    ;;
  18)  # the collection's slow camera compile: which part of its program makes it slow
    run 500 collect_render python3 bench/bench_collect_render.py --config=bowl.py --batch 32 \
        --variants collect,barrier,all_outputs,expanded,head_only,no_shard_map,wrists_only,chunk8 \
        --timeout 60 --dump collect --dump_dir "$logs/xla_dump" \
        --out "$out/collect_render.json"
    # the collection's camera program before and after XLA's passes, as text, in one file
    (cd "$logs/xla_dump" && find . -name "*optimizations.txt" -size +20k | head -8 |
        tar czf "$out/collect_render_hlo.tar.gz" -T -) && ls -la "$out/collect_render_hlo.tar.gz"
    ;;
  19)  # issue 5's evaluation speedup on an H100, issue 7's Groceries physics on the GPU
    eval_1024 400 eval
    run 250 physics_groceries python3 bench/bench_physics.py --scenes groceries \
        --batches 1024,4096 --steps 20 --out "$out/physics_groceries.json"
    ;;
  20)  # issue 3 on the GPU host: collection, the loader's threads against processes, the build
    run 200 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=32 --out=/tmp/bench_robot
    loader_and_build 150 90 140 --workers 0 --processes 4 8 12
    ;;
  21)  # issue 5 section 4 in one sitting: bowl.py:quick's Table I; again on the same warm machine,
    # the sweep resumes where the box ended (collection where it stopped, runs from checkpoints)
    # the human recordings' video needs OpenCV; without it, the two methods of robot data alone
    methods=${QUICK_METHODS:-act,mimicplay,egomimic_no_human,egomimic}
    python3 -c "import cv2" 2>/dev/null || { methods=act,egomimic_no_human;
      echo "no OpenCV here: no human recordings, methods $methods only" | tee -a "$out/gpu.txt"; }
    quick=${QUICK_CONFIG:-bowl.py:quick}  # laundry.py:quick, groceries.py:quick: their columns
    colors=()  # laundry: the unseen-shirt-color test beside every evaluation of the grid
    case "$quick" in
      laundry*) colors=("--shirt_colors=${QUICK_SHIRT_COLORS:-train,heldout}") ;;
    esac
    quick_sweep() {  # quick_sweep LOG SCENES: the sweep's box is SWEEP_BOX, 540 s unless set
      run "${SWEEP_BOX:-540}" "$1" python3 -m experiments.sweep --config=$quick \
          --config.data.sim.root=/tmp/quick_sim --methods=$methods \
          --parallel=${QUICK_PARALLEL:-4} --scenes="$2" ${colors[@]+"${colors[@]}"} --out=/tmp/sweep_quick \
          ${QUICK_FLAGS:-}
    }
    quick_sweep sweep_quick default
    # the same policies on the scenes they were trained on (the programs are the grid's: cache
    # hits), then the scene neither dataset saw (unless QUICK_SCENES=default), then new
    # placements drawn like the collection's: the policies within their data's distribution
    off_grid collected $quick $methods ""
    scenes=${QUICK_SCENES:-default,new}
    [ -f /tmp/sweep_quick/eval_default/summary.json ] && [ "$scenes" != default ] &&
      quick_sweep sweep_quick_scenes "$scenes"
    { [ -f /tmp/sweep_quick/eval_new/summary.json ] || [ "$scenes" = default ]; } &&
      off_grid random $quick $methods ""
    all_columns "${quick%%.py*}" "" /tmp/sweep_quick/tables_all
    quick_results /tmp/sweep_quick /tmp/quick_sim "$out/sweep_quick.tar.gz"
    ;;
  22)  # part 20 in about 6 minutes
    run 130 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=16 --config.collect.batch=16 --out=/tmp/bench_robot
    loader_and_build 110 90 100 --workers 0 --processes 4 8
    ;;
  23)  # issue 3's loader target in about 5 minutes (the collection's compile: 110 s did not do
      # on a cold cache, one H200, 2026-12-24)
    run 200 collect_robot python3 -m experiments.collect --config=bowl.py --embodiment=robot \
        --episodes=2 --config.collect.batch=2 --out=/tmp/bench_robot
    run 95 loader_device python3 bench/bench_loader.py --robot /tmp/bench_robot --batch 64 \
        --steps 30 --workers 8 0 --processes 4 8 12 --overlay_on device --overlay_hw "" \
        --out "$out/loader_device.json"
    ;;
  24)  # issue 5 section 4's new-scene test in one sitting: robot data in the default scene, the
    # human recordings in the new one (kept in aria_new/ and tfds_new/ beside part 21's: its robot
    # collection, where this machine has it, is reused), EgoMimic with and without them, both
    # evaluated in the new scene and the default; resumes as part 21 does
    run "${SWEEP_BOX:-540}" sweep_new_scene python3 -m experiments.sweep --config=bowl.py:quick \
        --config.data.sim.root=/tmp/quick_sim --config.collect.hand.scene_variant=new \
        --methods=egomimic_no_human,egomimic --parallel=2 --scenes=new,default \
        --out=/tmp/sweep_new_scene ${QUICK_FLAGS:-}
    quick_results /tmp/sweep_new_scene /tmp/quick_sim "$out/sweep_new_scene.tar.gz"
    ;;
  25)  # issue 5 section 4's Table II in one sitting: EgoMimic and its three ablations of the
    # paper (without the line; without line and mask; without action normalization; the one
    # without human data is Table I's) on bowl.py:quick's data, evaluated in both scenes; resumes
    # as part 21 does, and after part 21 on the same machine reuses its data and EgoMimic run
    run "${SWEEP_BOX:-540}" sweep_ablations python3 -m experiments.sweep --config=bowl.py:quick \
        --config.data.sim.root=/tmp/quick_sim \
        --methods=egomimic,no_line,no_line_no_mask,no_action_norm \
        --parallel=${QUICK_PARALLEL:-4} --scenes=${QUICK_SCENES:-default,new} \
        --out=/tmp/sweep_quick ${QUICK_FLAGS:-}
    # off the grid as part 21: the training scenes, then new placements like the collection's
    # (with QUICK_SCENES=default, without the new scene's grid)
    { [ -f /tmp/sweep_quick/eval_new/summary.json ] || [ "${QUICK_SCENES:-}" = default ]; } &&
      for layout in collected random; do
        off_grid $layout bowl.py:quick egomimic,no_line,no_line_no_mask,no_action_norm _ablations
      done
    all_columns bowl _ablations /tmp/sweep_quick/tables_ablations
    quick_results /tmp/sweep_quick /tmp/quick_sim "$out/sweep_ablations.tar.gz"
    ;;
  26)  # issue 3's loader target as a co-training meets it: both sources, side by side; the two
    # collections run at once (on one H200, 2026-12-24, two side by side took 203 s each)
    # COLLECT_S: each collection's box; HAND_FALLBACK: a folder of the same recordings, collected
    # elsewhere, that the loader reads if this machine's collection left none.
    collect_both "${COLLECT_S:-300}" collect bowl.py /tmp/bench_robot /tmp/bench_hand \
        "--episodes=2 --config.collect.batch=2" "--episodes=4 --config.collect.hand.batch=4"
    hand=/tmp/bench_hand
    if ! ls -d "$hand"/mps_*_vrs > /dev/null 2>&1 && [ -n "${HAND_FALLBACK:-}" ]; then
      hand=$HAND_FALLBACK
      echo "no recordings collected here: the loader reads $hand" | tee -a "$out/gpu.txt"
    fi
    run 150 loader_paired python3 bench/bench_loader.py --robot /tmp/bench_robot \
        --hand "$hand" --batch 64 --steps 30 --workers 0 --processes 4 8 \
        --overlay_on device --overlay_hw "" --out "$out/loader_paired.json"
    ;;
  27)  # the human recorder on the GPU (one H100, 2026-12-24: its frames' program at 2 frames per
    # map step had not compiled in 180 s, at 1 in 2.3 s), then issue 2's Groceries physics at 4096
    run 200 record_compile python3 bench/bench_record_compile.py --config=bowl.py --batch 4 \
        --timeout 180 --parallel 8 --dump render2 --dump_dir "$logs/xla_dump_record" \
        --out "$out/record_compile.json"
    (cd "$logs/xla_dump_record" 2>/dev/null && find . -name "*optimizations.txt" -size +20k |
        head -4 | tar czf "$out/record_compile_hlo.tar.gz" -T -) && ls -la "$out"/*hlo.tar.gz
    run 180 collect_hand python3 -m experiments.collect --config=bowl.py --embodiment=hand \
        --episodes=4 --config.collect.hand.batch=4 --out=/tmp/bench_hand
    run 250 physics_groceries python3 bench/bench_physics.py --scenes groceries --batches 4096 \
        --steps 20 --out "$out/physics_groceries.json"
    ;;
  28)  # two H200 sittings collected the same seed's demonstrations with 5.12 and 5.28 points
    # (2026-12-25): the programs' compile options (the config's default since) repeat on one
    # machine (the tenth sitting); do two machines write the same files: the default's digests
    # against an earlier sitting's JSON (REPEAT_AGAINST, when the file is there)
    against=${REPEAT_AGAINST:-docs/results/collect_repeat_h200_digests.json}
    run 330 collect_repeat python3 bench/collect_repeat.py --config=bowl.py:quick --episodes 8 \
        --repeats 2 --variants default,nondeterministic --parallel 4 --timeout 300 \
        --work /tmp/collect_repeat --out "$out/collect_repeat.json" \
        $([ -f "$against" ] && echo "--against $against")
    ;;
  29)  # issue 5's scaling comparison: the two collections at once (each resumes where it stopped),
    # then the experiment's builds (3 at once), trainings (3 at once) and evaluations
    # The train steps compile (--compile_only, into the persistent cache) beside the collections:
    # at 10000 steps three compiles took about 250 s after the builds (one H200, 2026-12-25).
    # The new placements are evaluated first (the grid has been at the floor at this scale).
    # SCALING_ONLY (methods, experiments.scaling --only) makes it one of several sittings: e.g.
    # act,egomimic_no_human in one and egomimic in another (each about 900 s of commands), the
    # table from both folders with --merge (the robot collection is the same 64 in each: it
    # repeats; without egomimic no human collection is made).
    # (SCALING_RAW and SCALING_OUT move its folders, for tests)
    raw=${SCALING_RAW:-/tmp/scaling_raw} work=${SCALING_OUT:-/tmp/scaling} humans=64
    only=${SCALING_ONLY:-act,egomimic_no_human,egomimic}
    [[ ",$only," == *,egomimic,* ]] || humans=0
    scaling=(python3 -m experiments.scaling --config=bowl.py:quick --robot_raw=$raw/robot
             --hand_raw=$raw/aria --robot_hours=${SCALING_ROBOT_H:-0.57}
             --extra_hours=${SCALING_EXTRA_H:-0.28} --human_hours=${SCALING_HUMAN_H:-0,0.28}
             --layouts=${SCALING_LAYOUTS:-random:1,grid} --episodes=45 --parallel=3
             --build_parallel=3 --only=$only --out=$work ${QUICK_FLAGS:-})
    collected() {
      [ "$(ls $raw/robot 2>/dev/null | grep -c 'hdf5$')" -ge 64 ] &&
        [ "$(ls -d $raw/aria/mps_*_vrs 2>/dev/null | wc -l)" -ge $humans ]
    }
    ahead=""
    if ! collected; then
      XLA_PYTHON_CLIENT_PREALLOCATE=false run "${COLLECT_S:-330}" scaling_compile \
          "${scaling[@]}" --compile_only > /dev/null &
      ahead=$!
    fi
    # a fifth of the card left for the compiles' autotuning (the robot's alone: .6)
    mem=.4 hand_out=$raw/aria
    [ "$humans" -gt 0 ] || mem=.6 hand_out=""
    COLLECT_MEM=$mem collect_both "${COLLECT_S:-330}" scaling bowl.py:quick $raw/robot \
        "$hand_out" --episodes=64 --episodes=64
    [ -n "$ahead" ] && { wait "$ahead"; tail -n 4 "$logs/scaling_compile.log"; }
    collected && run "${SWEEP_BOX:-540}" scaling "${scaling[@]}"
    quick_results $work $raw/robot "$out/scaling.tar.gz"
    ;;
  30)  # issue 5's speed figures were taken without deterministic ops: their price, and whether
    # the batched program repeats without them (the bench compares its two episodes)
    for det in on off; do
      mkdir -p /tmp/eval_det_$det
      JAX_COMPILATION_CACHE_DIR=/tmp/eval_det_$det run 300 eval_deterministic_$det \
          python3 bench/bench_eval.py --config=bowl.py --envs=512 --policies=2 --episode_s=10 \
          --cpu_episodes=0 --render_chunk 8 --programs split --deterministic $det \
          --out "$out/eval_deterministic_$det.json"
    done
    ;;
  31)  # the human recorder's collections of one seed gave 11.48 and 11.38 points per recording in
    # two sittings (2026-12-25): part 28's question for it (REPEAT_AGAINST_HAND as there)
    against=${REPEAT_AGAINST_HAND:-docs/results/collect_repeat_hand_h200_digests.json}
    run 300 collect_repeat_hand python3 bench/collect_repeat.py --config=bowl.py:quick \
        --embodiment hand --episodes 4 --repeats 2 --variants default,nondeterministic \
        --parallel 4 --timeout 260 --work /tmp/collect_repeat_hand \
        --out "$out/collect_repeat_hand.json" $([ -f "$against" ] && echo "--against $against")
    ;;
  *) echo "part $part: expected 0 to 31" >&2; exit 2 ;;
esac
