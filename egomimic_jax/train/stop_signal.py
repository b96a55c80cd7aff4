"""A termination request (SIGTERM, SIGINT) turned into a checkpoint of the step just taken.

A training stopped by a time box, a cluster's preemption, Ctrl-C or a sweep stopping its children
gets SIGTERM or SIGINT. With the default action the process ends where it stands and the run
resumes from its last periodic checkpoint, losing up to train.checkpoint_every steps. Inside
`requests()` the first such signal only sets an event: the training loop checks it after every
step, logs and saves the step just taken, and raises Stopped (a SystemExit with status 128 + the
signal's number), so the loader and the checkpoint manager are closed on the way out and the run
resumes from that step.

A signal arrives in Python only between bytecodes: during a long compile or a device wait it
waits for the call to return (a parent stopping its children kills those still compiling once
their grace is over). Once the handler has run it starts a `grace_s` timer, after which the
process exits at once (what the default action would have done) unless it has left `requests()`
by then, so a save or a step that hangs cannot keep it; a second signal exits at once too, unless
it comes within `same_s` (1 s) of the first: a signal to a whole process group (`timeout`'s at a
time box's end, Ctrl-C in a terminal) reaches a child together with its parent's forward of it,
and those two are one request (a run stopped so exited without its save, one H200, 2026-12-25).
A checkpoint being written then is not left half-written: orbax writes into a temporary folder
and renames it when complete.

Only in the main thread of a single-process job: with several processes (jax.distributed) one
host's signal would have it save alone while the others step on, so there `requests()` installs
nothing and the signals keep their default action.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

SIGNALS = (signal.SIGTERM, signal.SIGINT)
GRACE_S = 20.0
SAME_S = 1.0  # a signal this soon after the first is the same request


class Stopped(SystemExit):
  """Raised by the training loop after a requested stop's checkpoint is saved."""


@contextlib.contextmanager
def requests(enabled: bool = True, grace_s: float = GRACE_S, same_s: float = SAME_S):
  """Within: SIGTERM and SIGINT set the yielded threading.Event (None when not enabled, or not
  in the main thread); the event's `signum` attribute says which came. The previous handlers are
  restored on the way out."""
  if not enabled or threading.current_thread() is not threading.main_thread():
    yield None
    return
  event = threading.Event()
  event.signum = None
  timers, first = [], []

  def on_signal(signum, frame):
    del frame
    if event.is_set():
      if time.monotonic() - first[0] < same_s:
        return  # the first request again (a group's signal and a parent's forward of it)
      os._exit(128 + signum)  # a second request: now
    first.append(time.monotonic())
    event.signum = signum
    event.set()
    timers.append(threading.Timer(grace_s, os._exit, (128 + signum,)))
    timers[-1].daemon = True
    timers[-1].start()

  previous = {s: signal.signal(s, on_signal) for s in SIGNALS}
  try:
    yield event
  finally:  # left in time (the stop saved, or no request): the grace timer is not needed
    for t in timers:
      t.cancel()
      t.join()
    for s, handler in previous.items():
      signal.signal(s, handler)


def stopped(event, where: str) -> Stopped:
  """The exception to raise once `event`'s stop is saved (status 128 + the signal's number), its
  reason printed."""
  signum = event.signum or signal.SIGTERM
  print(f"{where}: stopped by {signal.Signals(signum).name}; the checkpoint of this step is "
        "saved, the run resumes from it", flush=True)
  return Stopped(128 + signum)
