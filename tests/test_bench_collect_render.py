"""bench/bench_collect_render.py: its variants of the collection's camera program compile and run,
each in its own process, and the report says what each took (slow: each process compiles the
smoke config's reset, about a minute on 2 cores)."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "bench_collect_render.py"


@pytest.mark.slow
def test_variants_report(tmp_path):
  out = tmp_path / "cr.json"
  run = subprocess.run([sys.executable, str(BENCH), "--config=bowl.py:smoke", "--batch=2",
                        "--variants=expanded,head_only", "--iters=1", "--timeout=400",
                        f"--out={out}"], capture_output=True, text=True, timeout=900,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"))
  assert run.returncode == 0, run.stderr[-2000:]
  rows = json.loads(out.read_text())["rows"]
  assert [r["variant"] for r in rows] == ["expanded", "head_only"]
  for r in rows:
    assert "error" not in r, r
    assert r["compile_s"] > 0 and r["call_s"] > 0
  # bowl.py:smoke chunks of 100 steps, 2 episodes: 2 wrists x 100 x 2 + head 3 per 5 steps x 2.
  assert rows[0]["frames"] == 2 * 2 * 100 + 2 * 60
  assert rows[1]["frames"] == 2 * 60


def test_unknown_variant_is_refused():
  run = subprocess.run([sys.executable, str(BENCH), "--variants=nope"], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, JAX_PLATFORMS="cpu"))
  assert run.returncode == 2 and "nope" in run.stderr


def test_dump_of_a_variant_not_run_is_refused():
  run = subprocess.run([sys.executable, str(BENCH), "--variants=collect", "--dump=head_only"],
                       capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"))
  assert run.returncode == 2 and "head_only" in run.stderr and "--dump" in run.stderr
