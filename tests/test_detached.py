"""bench/detached.sh: a job started in its own session, followed across calls."""

import os
import pathlib
import signal
import subprocess
import time

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "bench" / "detached.sh"


def _sh(tmp_path, *args, timeout=30):
  return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True,
                        timeout=timeout, env=dict(os.environ, DETACHED_DIR=str(tmp_path)))


def test_a_job_runs_in_its_own_session_and_each_follow_prints_what_is_new(tmp_path):
  """start puts the job in a new session (the device keeps those between calls) and a second
  start does nothing; follow prints only the lines since the last follow, 124 while the job
  runs, then its exit status."""
  first = _sh(tmp_path, "start", "job", "bash", "-c", "echo one; sleep 4; echo two; exit 7")
  assert "started in its own session" in first.stdout, first.stdout + first.stderr
  again = _sh(tmp_path, "start", "job", "echo", "never")
  assert "started before" in again.stdout
  pid = int((tmp_path / "job.pid").read_text())
  assert os.getsid(pid) == pid != os.getsid(0)  # the leader of a session of its own
  running = _sh(tmp_path, "follow", "job", "1")
  assert running.returncode == 124 and "one" in running.stdout and "still running" in running.stdout
  ended = _sh(tmp_path, "follow", "job", "20")
  assert ended.returncode == 0, ended.stdout
  assert "one" not in ended.stdout and "two" in ended.stdout and "exit status 7" in ended.stdout
  assert "never" not in (tmp_path / "job.log").read_text()


def test_a_killed_job_is_reported_gone(tmp_path):
  _sh(tmp_path, "start", "job", "sleep", "60")
  pid = int((tmp_path / "job.pid").read_text())
  os.killpg(pid, signal.SIGKILL)
  time.sleep(0.5)
  gone = _sh(tmp_path, "follow", "job", "10")
  assert gone.returncode == 3 and "without an exit status" in gone.stdout, gone.stdout
  assert _sh(tmp_path, "follow", "never", "1").returncode == 2
