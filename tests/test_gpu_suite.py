"""bench/gpu_suite.sh: every part its header documents is one the script runs, and the reverse."""

import os
import pathlib
import re
import subprocess
import sys
import time

SUITE = pathlib.Path(__file__).resolve().parents[1] / "bench" / "gpu_suite.sh"


def test_documented_parts_are_the_cases():
  text = SUITE.read_text()
  documented = {int(n) for n in re.findall(r"^#\s+bash bench/gpu_suite\.sh OUT_DIR (\d+)\b", text,
                                           re.M)}
  cases = {int(n) for n in re.findall(r"^  (\d+)\)", text, re.M)}
  assert documented == cases, (f"{SUITE}: header documents {sorted(documented)}, "
                                f"cases {sorted(cases)}")
  lo, hi = min(cases), max(cases)
  assert f"expected {lo} to {hi}" in text
  assert cases == set(range(lo, hi + 1)), f"{SUITE}: parts {sorted(cases)} have a gap"


def test_script_parses():
  subprocess.run(["bash", "-n", str(SUITE)], check=True)


def test_gpu_benchmarks_import_without_opencv_and_orbax():
  """The GPU machine lacks OpenCV, and the loader's wheels leave no room for orbax's: the robot
  collection and the loader bench import neither."""
  code = ("import sys\n"
          "for m in ('cv2', 'orbax', 'orbax.checkpoint', 'tensorstore'): sys.modules[m] = None\n"
          "import experiments.collect, data_pipelines.build, egomimic_jax.data.loader\n"
          "print('ok')\n")
  root = SUITE.parents[1]
  out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"), timeout=300)
  assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]


def _suite_function(name: str) -> str:
  text = SUITE.read_text()
  start = text.index(f"\n{name}() {{") + 1
  return text[start:text.index("\n}\n", start) + 3]


def test_suite_time_clips_every_box(tmp_path):
  """SUITE_S=N: a box that would end later than N s after the start is cut to fit, and one with
  under 5 s left is skipped, so that the reports still get packed inside the device's limit;
  each box leaves STOP_S s for its step's stop."""
  script = (_suite_function("run") + f"logs={tmp_path}\nSUITE_START=$(date +%s)\n"
            "run 100 clipped bash -c 'echo started; sleep 30'; echo rc=$?\n"
            "SUITE_S=10 run 100 skipped echo never; echo rc=$?\n"
            # an absolute end, as a call sets before its install: it replaces SUITE_S
            "SUITE_END=$(($(date +%s) + 31)) run 100 until_end echo ended; echo rc=$?\n")
  out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, SUITE_S="28", STOP_S="2"))
  assert "(limit 6s)" in out.stdout and "started" in out.stdout, out.stdout
  assert "skipped skipped: the suite's time" in out.stdout and "never" not in out.stdout, out.stdout
  assert re.search(r"until_end \(limit (8|9)s\)", out.stdout), out.stdout
  assert "ended" in out.stdout, out.stdout
  assert out.stdout.count("rc=") == 3, out.stdout
  assert (tmp_path / "clipped.log").read_text().strip() == "started"


def test_a_box_ends_its_whole_step_and_does_not_wait_for_what_it_left(tmp_path):
  """At a box's end the step's processes are stopped, one deaf to SIGTERM killed STOP_S later,
  and a process the step left behind holding its output (a killed training's orphaned loader
  worker) neither keeps the suite waiting nor survives."""
  marker = f"orphan_{os.getpid()}"
  script = (_suite_function("run") + f"logs={tmp_path}\n"
            # a child that outlives its parent, holding the step's stdout
            f"run 30 orphan bash -c '(exec -a {marker} sleep 300) & echo left'; echo rc=$?\n"
            "run 2 deaf bash -c 'trap \"\" TERM; echo deaf; sleep 300 & wait'; echo rc=$?\n")
  t = time.monotonic()
  out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, STOP_S="2"))
  waited = time.monotonic() - t
  assert "left" in out.stdout and "deaf" in out.stdout, out.stdout
  assert out.stdout.count("rc=") == 2 and "rc=137" in out.stdout, out.stdout
  assert waited < 20, (waited, out.stdout)
  survivors = subprocess.run(["pgrep", "-f", marker], capture_output=True, text=True).stdout
  assert not survivors.strip(), f"left running: {survivors}"


def test_both_collections_return_without_waiting_for_the_callers_own_job(tmp_path):
  """collect_both waits for its two collections only: part 29 compiles the train steps beside
  them and joins that job itself."""
  fake = tmp_path / "bin"
  fake.mkdir()
  (fake / "python3").write_text("#!/bin/bash\necho \"collected $*\"\n")
  (fake / "python3").chmod(0o755)
  script = (_suite_function("run") + _suite_function("collect_both") + f"logs={tmp_path}\n"
            "sleep 30 & ahead=$!\n"
            "collect_both 20 c bowl.py:quick /tmp/r /tmp/h --episodes=2 --episodes=1\n"
            "echo returned; kill $ahead\n")
  t = time.monotonic()
  out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, PATH=f"{fake}:{os.environ['PATH']}"))
  assert time.monotonic() - t < 15, out.stdout
  assert "returned" in out.stdout, out.stdout + out.stderr
  assert "--embodiment=robot --episodes=2" in (tmp_path / "c_robot.log").read_text()
  assert "--embodiment=hand --episodes=1" in (tmp_path / "c_hand.log").read_text()


def _fake_bin(tmp_path) -> pathlib.Path:
  """nvidia-smi and a python3 that logs its arguments to calls.log and, as experiments.collect,
  writes 64 empty episodes or recordings into --out."""
  fake = tmp_path / "bin"
  fake.mkdir()
  (fake / "nvidia-smi").write_text("#!/bin/bash\necho 'name\nFake GPU'\n")
  (fake / "python3").write_text(f"""#!/bin/bash
echo "$*" >> {tmp_path}/calls.log
out=$(printf '%s\\n' "$@" | sed -n 's/^--out=//p')
case "$*" in
  *"experiments.collect"*"--embodiment=robot"*)
    mkdir -p "$out"; for i in $(seq 1 64); do touch "$out/episode_$i.hdf5"; done ;;
  *"experiments.collect"*"--embodiment=hand"*)
    for i in $(seq 1 64); do mkdir -p "$out/mps_episode_${{i}}_vrs"; done ;;
esac
""")
  for f in fake.iterdir():
    f.chmod(0o755)
  return fake


def test_scaling_part_in_sittings_collects_and_trains_only_what_its_methods_need(tmp_path):
  """Part 29 with SCALING_ONLY: a sitting without EgoMimic makes no human collection and passes
  --only; without SCALING_ONLY both collections and every method."""
  fake = _fake_bin(tmp_path)
  for only, name in (("act,egomimic_no_human", "a"), ("", "all")):
    env = dict(os.environ, PATH=f"{fake}:{os.environ['PATH']}", SCALING_ONLY=only,
               SCALING_RAW=str(tmp_path / name / "raw"), SCALING_OUT=str(tmp_path / name / "w"),
               JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"), COLLECT_S="20", SWEEP_BOX="20")
    if not only:
      del env["SCALING_ONLY"]
    out = subprocess.run(["bash", str(SUITE), str(tmp_path / name / "out"), "29"], env=env,
                         capture_output=True, text=True, timeout=120, cwd=SUITE.parents[1])
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    calls = (tmp_path / "calls.log").read_text().splitlines()
    (tmp_path / "calls.log").unlink()
    collects = [c for c in calls if "experiments.collect" in c]
    scaling = [c for c in calls if "experiments.scaling" in c]
    if only:
      assert len(collects) == 1 and "--embodiment=robot --episodes=64" in collects[0], calls
      assert all("--only=act,egomimic_no_human" in c for c in scaling) and len(scaling) == 2
    else:
      assert sorted("--embodiment=hand" in c for c in collects) == [False, True], calls
      assert all("--only=act,egomimic_no_human,egomimic" in c for c in scaling), calls
    assert any("--compile_only" in c for c in scaling) and any(
        "--compile_only" not in c for c in scaling), calls
