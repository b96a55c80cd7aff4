"""A worker process that ends when the process that started it is gone.

A ProcessPoolExecutor's spawned workers outlive a parent killed with SIGKILL: each holds its
own end of the task queue's pipe, so it never sees the queue close and waits on it forever. A
training stopped that way (a run stuck in a compile is killed once its grace is over) left its
loader's workers behind, idle, with their memory and their datasets open, and with them
multiprocessing's resource tracker, until something killed them by hand.

  exit_with_parent(parent_pid)   # in the worker, e.g. as (part of) the pool's initializer

starts a daemon thread that polls the worker's parent every `poll_s` and ends the process
(`os._exit`, status 1) once its parent is no longer `parent_pid` (the orphan is re-parented to
init or a subreaper). Polling works on every POSIX system and does not depend on which thread
started the worker (Linux's PR_SET_PDEATHSIG fires when that thread ends, and a pool's workers
are started by whichever thread submits first).
"""

from __future__ import annotations

import os
import threading
import time

POLL_S = 1.0


def exit_with_parent(parent_pid: int, poll_s: float = POLL_S) -> threading.Thread:
  """Starts the watching thread (a daemon) -> it. Ends this process at once if its parent is
  already not `parent_pid`."""
  parent_pid = int(parent_pid)
  if os.getppid() != parent_pid:
    os._exit(1)
  def watch():
    while True:
      time.sleep(poll_s)
      if os.getppid() != parent_pid:
        os._exit(1)

  thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
  thread.start()
  return thread
