"""bench/bench_record_compile.py: the human recorder's programs compile and run, each in its own
process, and the report says what each took (slow: each process compiles the smoke config's
reset, about a minute on 2 cores)."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "bench_record_compile.py"


@pytest.mark.slow
def test_programs_report(tmp_path):
  out = tmp_path / "rc.json"
  run = subprocess.run([sys.executable, str(BENCH), "--config=bowl.py:smoke", "--batch=2",
                        "--variants=render1,step", "--iters=1", "--timeout=400", "--parallel=2",
                        f"--out={out}"], capture_output=True, text=True, timeout=900,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"))
  assert run.returncode == 0, run.stderr[-2000:]
  saved = json.loads(out.read_text())
  assert saved["meta"]["parallel"] == 2
  rows = saved["rows"]
  assert [r["variant"] for r in rows] == ["render1", "step"]
  for r in rows:
    assert "error" not in r, r
    assert r["compile_s"] > 0 and r["call_s"] > 0
  # bowl.py:smoke: 2 s chunks at 120 Hz, a frame every 4 control steps, 2 recordings.
  assert rows[0]["frames"] == 2 * 240 // 4 and rows[0]["render_chunk"] == 1
  assert rows[1]["control_steps"] == 2


def test_unknown_variant_is_refused():
  run = subprocess.run([sys.executable, str(BENCH), "--variants=nope"], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, JAX_PLATFORMS="cpu"))
  assert run.returncode == 2 and "nope" in run.stderr
