"""bench/gpu_suite.sh: every part its header documents is one the script runs, and the reverse."""

import pathlib
import re
import subprocess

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
