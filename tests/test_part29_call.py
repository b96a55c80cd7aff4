"""bench/part29_call.sh: every call of a detached part 29 the same command, each bringing back
what the job has done so far."""

import os
import pathlib
import subprocess
import tarfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
FAKE_SUITE = """#!/bin/bash
echo "suite $1 part $2 flags=$QUICK_FLAGS box=$SWEEP_BOX collect=$COLLECT_S"
mkdir -p "$WORK/runs/act" "$WORK/eval_default" "$1"
printf 'policy: 5/10 [00:01<00:01, 9.9step/s]\\r' > "$WORK/runs/act/train.log"
echo '{"n": 45}' > "$WORK/eval_default/summary.json"
echo collected > "$1/scaling_robot.log"
sleep 4
echo trained
echo '{}' > "$1/scaling.json"; tar czf "$1/scaling.tar.gz" -C "$1" scaling.json
"""


def test_a_call_follows_the_job_and_brings_back_what_it_has_so_far(tmp_path):
  suite = tmp_path / "suite.sh"
  suite.write_text(FAKE_SUITE)
  env = dict(os.environ, SUITE=str(suite), WORK=str(tmp_path / "work"), R29=str(tmp_path / "r29"),
             DETACHED_DIR=str(tmp_path / "detached"))

  def call(out, seconds):
    end = str(int(time.time()) + seconds)
    return subprocess.run(["bash", "bench/part29_call.sh", str(out), end], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)

  first = call(tmp_path / "out1", 17)  # 2 s of following, the job still running
  assert first.returncode == 124, first.stdout + first.stderr
  follow = (tmp_path / "out1" / "follow.log").read_text()
  assert "part 29 flags=--config.train.steps=10000 box=2400 collect=600" in follow, follow
  assert "still running" in follow and "trained" not in follow
  assert "9.9step/s" in (tmp_path / "out1" / "runs.log").read_text()
  with tarfile.open(tmp_path / "out1" / "evals.tar.gz") as t:
    assert any(n.endswith("eval_default/summary.json") for n in t.getnames())
  assert (tmp_path / "out1" / "scaling_robot.log").is_file()
  second = call(tmp_path / "out2", 30)  # the same command: it follows, it does not start again
  assert second.returncode == 0, second.stdout + second.stderr
  follow = (tmp_path / "out2" / "follow.log").read_text()
  assert "trained" in follow and "exit status 0" in follow and "flags=" not in follow, follow
  assert (tmp_path / "out2" / "scaling.tar.gz").is_file()
  assert not (tmp_path / "out2" / "evals.tar.gz").exists()
