"""train/stop_signal.py: a termination request sets an event instead of ending the process, a
second one or the grace time ends it, and nothing is installed where it cannot work."""

import os
import signal
import subprocess
import sys
import threading
import time

from egomimic_jax.train import stop_signal


def test_a_request_sets_the_event_and_the_handlers_come_back():
  before = {s: signal.getsignal(s) for s in stop_signal.SIGNALS}
  with stop_signal.requests(grace_s=60.0) as stop:
    assert stop is not None and not stop.is_set()
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: no KeyboardInterrupt, a request
    time.sleep(0.05)
    assert stop.is_set() and stop.signum == signal.SIGINT
    assert stop_signal.stopped(stop, "here").code == 128 + signal.SIGINT
  assert {s: signal.getsignal(s) for s in stop_signal.SIGNALS} == before
  # left in time: its grace timer would otherwise end this process a minute from now
  assert not [t for t in threading.enumerate() if isinstance(t, threading.Timer) and t.is_alive()]


def test_nothing_is_installed_when_disabled_or_off_the_main_thread():
  before = signal.getsignal(signal.SIGTERM)
  with stop_signal.requests(enabled=False) as stop:
    assert stop is None and signal.getsignal(signal.SIGTERM) is before
  seen = []

  def body():
    with stop_signal.requests() as s:
      seen.append(s)

  t = threading.Thread(target=body)
  t.start()
  t.join()
  assert seen == [None]


def _child(script: str) -> tuple[int, float]:
  code = ("import os, signal, time\n"
          "from egomimic_jax.train import stop_signal\n" + script)
  t0 = time.perf_counter()
  r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                     cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
  return r.returncode, time.perf_counter() - t0


def test_a_second_request_or_the_grace_time_ends_the_process():
  rc, _ = _child("with stop_signal.requests(grace_s=60.0, same_s=0.2):\n"
                 "  os.kill(os.getpid(), signal.SIGTERM)\n"
                 "  time.sleep(0.5)\n"
                 "  os.kill(os.getpid(), signal.SIGTERM)\n"
                 "  time.sleep(30)\n")
  assert rc == 128 + signal.SIGTERM


def test_the_same_request_twice_at_once_is_one_request():
  """A process group's SIGTERM and the parent's forward of it, arriving together: the process
  goes on to save and leave requests() as after one signal."""
  rc, _ = _child("with stop_signal.requests(grace_s=60.0) as stop:\n"
                 "  os.kill(os.getpid(), signal.SIGTERM)\n"
                 "  time.sleep(0.05)\n"
                 "  os.kill(os.getpid(), signal.SIGTERM)\n"
                 "  time.sleep(0.5)  # the save\n"
                 "  assert stop.is_set()\n"
                 "raise SystemExit(7)\n")
  assert rc == 7
  rc, wall = _child("with stop_signal.requests(grace_s=0.5):\n"
                    "  os.kill(os.getpid(), signal.SIGTERM)\n"
                    "  time.sleep(30)  # a long compile that never looks at the event\n")
  assert rc == 128 + signal.SIGTERM and wall < 20
