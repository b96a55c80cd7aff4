"""bench/gpu_suite.sh: every part its header documents is one the script runs, and the reverse."""

import os
import pathlib
import re
import subprocess
import sys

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
