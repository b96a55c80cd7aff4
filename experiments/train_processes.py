"""Several cotrain runs at once, each in its own process, sharing this host's accelerators.

A sweep's runs are independent, and at the sizes a sweep trains the step leaves most of a large
GPU idle, while each run spends minutes compiling its own program on the host's cores. Training
N of them at once overlaps those compiles and lets the device interleave N steps. Each child
trains exactly what `loop.train(config, workdir)` trains in this process (same rng, same data
order, same checkpoints), so a run's result does not depend on what ran beside it, and a killed
sweep resumes every run from its own last checkpoint.

Memory: with more than one process on a GPU, XLA's default (preallocating three quarters of the
card's memory per process) would let only the first one start. Unless the caller set
XLA_PYTHON_CLIENT_PREALLOCATE or XLA_PYTHON_CLIENT_MEM_FRACTION, the children allocate on demand
instead (`XLA_PYTHON_CLIENT_PREALLOCATE=false`).

Each child writes its console output (progress bar included) to <workdir>/train.log; this
process shows one bar over the runs. A child that fails does not stop the others: their results
stand, and the failures are raised together at the end with the tail of each one's log.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import pathlib
import signal
import threading
import time
from multiprocessing import connection

from tqdm import tqdm

from egomimic_jax.train import stop_signal

LOG_NAME = "train.log"
# a stopped child's time to save its step: its own grace timer's, and a little to exit
STOP_GRACE_S = stop_signal.GRACE_S + 5.0
_TAIL_LINES = 15
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
  """On Linux, SIGTERM for this process when the one that started it dies, however it dies: a
  sweep killed at its time limit leaves no orphan training beside the next one."""
  try:
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
  except (OSError, AttributeError):
    pass  # elsewhere the parent's own SIGTERM handler still stops its children


def _console_to(log) -> None:
  """A child's start: SIGTERM when its parent dies, stdout and stderr appended to `log`."""
  die_with_parent()
  log = pathlib.Path(log)
  log.parent.mkdir(parents=True, exist_ok=True)
  fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
  os.dup2(fd, 1)  # file descriptors, so XLA's own C++ logging lands in the log too
  os.dup2(fd, 2)
  os.close(fd)


@contextlib.contextmanager
def _environment(variables: dict):
  """os.environ with `variables` set inside the block (spawned children copy it at start)."""
  saved = {k: os.environ.get(k) for k in variables}
  os.environ.update(variables)
  try:
    yield
  finally:
    for k, v in saved.items():
      if v is None:
        os.environ.pop(k, None)
      else:
        os.environ[k] = v


def _train_child(config_dict: dict, workdir: str) -> None:
  """The child's body: console to <workdir>/train.log, then loop.train (jax imported here)."""
  _console_to(pathlib.Path(workdir) / LOG_NAME)
  import ml_collections  # noqa: PLC0415

  from egomimic_jax.train import loop  # noqa: PLC0415

  loop.train(ml_collections.ConfigDict(config_dict), workdir)


def tail(path: pathlib.Path) -> str:
  """The last non-empty lines of a child's log (progress bars' carriage returns as lines)."""
  if not path.is_file():
    return "(no log)"
  lines = path.read_text(errors="replace").replace("\r", "\n").splitlines()
  return "\n".join([line for line in lines if line.strip()][-_TAIL_LINES:])


def _exit_on_signal(signum, frame) -> None:
  del frame
  raise SystemExit(128 + signum)


def stop_children(processes: list, grace_s: float = STOP_GRACE_S) -> None:
  """SIGTERM to every live process at once, then SIGKILL to those still alive `grace_s` after it:
  one grace for all of them, not one each. A child in a long compile cannot run its Python
  signal handler (stop_signal) until the compile returns, so three runs compiling at once used
  to take three graces to stop: 75 s, past the end of a time-boxed call (one H200, 2026-12-25).
  A run killed so resumes from its last checkpoint."""
  for p in processes:
    if p.is_alive():
      p.terminate()
  deadline = time.monotonic() + grace_s
  for p in processes:
    p.join(max(0.0, deadline - time.monotonic()))
  for p in processes:
    if p.is_alive():
      p.kill()
      p.join()


def child_environment(processes: int, environ=None) -> dict:
  """The variables a child needs beyond the parent's, for `processes` trainings at once: on-demand
  GPU memory, and how many trainings share the host's cores (the loader's "auto" worker
  processes divide them: data/loader.py auto_processes)."""
  from egomimic_jax.data.loader import RUNS_ON_HOST_ENV  # noqa: PLC0415 (TFDS: not at import)

  environ = os.environ if environ is None else environ
  out = {}
  if processes > 1 and not ({"XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_MEM_FRACTION"}
                            & set(environ)):
    out["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
  if processes > 1 and RUNS_ON_HOST_ENV not in environ:
    out[RUNS_ON_HOST_ENV] = str(processes)
  return out


def train_in_processes(runs: dict, processes: int, poll_s: float = 1.0, ready=None) -> dict:
  """Trains {workdir: config} with at most `processes` children at once -> {workdir: wall s}.

  ready: optional callable(workdir) -> bool, asked every poll_s for the pending runs in order:
  a run starts once it says True (its datasets are built); what it raises ends the trainings
  (the running ones saved, as on a stop) and is raised.
  Raises RuntimeError naming every run that failed (exit code and the end of its train.log),
  after the others have finished.
  """
  if processes < 1:
    raise ValueError(f"processes={processes}: expected at least 1")
  if os.environ.get("JAX_COORDINATOR_ADDRESS"):
    raise ValueError("runs in processes on several hosts: each host would start its own children "
                     "outside the distributed job; train them one at a time there")
  ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no inherited jax backend
  environment = _environment(child_environment(processes))
  environment.__enter__()  # spawned children copy the environment at start
  pending = list(runs.items())
  running: dict = {}  # sentinel -> (workdir, process, start time)
  walls, failed = {}, []
  bar = tqdm(total=len(pending), desc=f"runs ({processes} at once)", unit="run",
             dynamic_ncols=True)
  on_term = None
  if threading.current_thread() is threading.main_thread():  # a SIGTERM unwinds through finally
    on_term = signal.signal(signal.SIGTERM, _exit_on_signal)
  try:
    while pending or running:
      while len(running) < processes:
        first = next((i for i, (w, _) in enumerate(pending) if ready is None or ready(w)), None)
        if first is None:
          break
        workdir, config = pending.pop(first)
        workdir = pathlib.Path(workdir)
        p = ctx.Process(target=_train_child, args=(config.to_dict(), str(workdir)),
                        name=f"train {workdir.name}")
        p.start()
        running[p.sentinel] = (workdir, p, time.perf_counter())
        bar.write(f"{workdir}: training {config.method} (seed {config.seed}) in process "
                  f"{p.pid}; its console: {workdir / LOG_NAME}")
      if not running:  # every pending run waits for its data
        time.sleep(poll_s)
      for sentinel in connection.wait(list(running), timeout=poll_s):
        workdir, p, t0 = running.pop(sentinel)
        p.join()
        walls[workdir] = time.perf_counter() - t0
        if p.exitcode == 0:
          bar.write(f"{workdir}: finished in {walls[workdir]:.0f} s")
        else:
          failed.append((workdir, p.exitcode))
          bar.write(f"{workdir}: FAILED (exit code {p.exitcode}) after {walls[workdir]:.0f} s")
        bar.update(1)
  finally:  # interrupted: each child saves its step (stop_signal)
    stop_children([p for _, p, _ in running.values()])
    bar.close()
    if on_term is not None:
      signal.signal(signal.SIGTERM, on_term)
    environment.__exit__(None, None, None)
  if failed:
    raise RuntimeError("training failed in " + "; ".join(
        f"{w} (exit code {code}); the end of {w / LOG_NAME}:\n{tail(w / LOG_NAME)}"
        for w, code in failed))
  return walls


PRECOMPILE_LOG = "precompile.log"


def _job_child(log: str, target, args: tuple, niceness: int = 0) -> None:
  """A background job's body: console to `log`, its niceness raised by `niceness` (before any
  thread starts, so XLA's compile threads inherit it), then target(*args)."""
  _console_to(log)
  if niceness:
    os.nice(niceness)
  target(*args)


def compile_train_steps(config_dict: dict) -> None:
  """precompile.train_steps of a run's config (a background job's target)."""
  import ml_collections  # noqa: PLC0415

  from egomimic_jax.train import precompile  # noqa: PLC0415

  seconds = precompile.train_steps(ml_collections.ConfigDict(config_dict))
  print("compiled " + ", ".join(f"{k} in {v:.0f} s" for k, v in seconds.items()), flush=True)


class Background:
  """Jobs run in spawned children while this process does something else, `processes` at a
  time: [(label, log path, target, args)], target a module-level function. Used to compile
  programs into the persistent compilation cache ahead of their use (experiments.sweep) and to
  build the robot dataset while the human recordings are collected (experiments.sim_data).

  wait() returns once all are done and reports each. A failed job is only reported (what it
  compiled is then compiled where it is used), unless `required`: then wait() raises the failures
  together, each with the end of its log. stop() ends them. The children allocate GPU memory on
  demand: what they do needs little of the card.

  `niceness` (added to this process's; 0 keeps it) lowers the children's CPU priority: a job
  that is only ahead of its use (a compile) should not slow what it overlaps. On one H200 host (16
  cores, 2026-12-24) four train-step compiles at normal priority took 236 to 311 s beside the
  robot collection, and the collection (its own compile, then its threaded frame compression)
  took 326 s, against 137 s in an earlier sitting without them.
  """

  def __init__(self, jobs: list, processes: int = 1, verb: str = "compiling ahead",
               required: bool = False, niceness: int = 0):
    self.pending, self.verb, self.required = list(jobs), verb, required
    self.niceness = niceness
    self.processes, self.running, self.started = max(1, processes), [], []
    self.ctx = multiprocessing.get_context("spawn")
    self._t0, self._failed = time.perf_counter(), []
    self._fill()

  def _fill(self) -> None:
    while self.pending and len(self.running) < self.processes:
      label, log, target, args = self.pending.pop(0)
      pathlib.Path(log).parent.mkdir(parents=True, exist_ok=True)
      pathlib.Path(log).touch()  # the console printed below exists from now on
      p = self.ctx.Process(target=_job_child, args=(str(log), target, args, self.niceness),
                           name=f"{self.verb} {label}")
      with _environment({"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}):
        p.start()  # a spawned child copies the environment now
      self.running.append((label, log, p))
      self.started.append(p)
      print(f"{label}: {self.verb} in process {p.pid}; its console: {log}", flush=True)

  def wait(self) -> None:
    while not self.poll():
      time.sleep(0.2)

  def poll(self) -> bool:
    """Reports the jobs that have ended and starts pending ones in their place, without waiting
    -> whether every job is done. Raises the required ones' failures together (wait() too)."""
    still = []
    for label, log, p in self.running:
      if p.is_alive():
        still.append((label, log, p))
        continue
      p.join()
      if p.exitcode == 0:
        print(f"{label}: done {self.verb} ({time.perf_counter() - self._t0:.0f} s waited)",
              flush=True)
      else:
        head = f"{label}: {self.verb} in process {p.pid} failed (exit code {p.exitcode})"
        end = f"the end of {log}:\n{tail(pathlib.Path(log))}"
        if self.required:
          self._failed.append(f"{head}; {end}")
        else:
          print(f"{head}; it is done where it is used. {end[0].upper()}{end[1:]}", flush=True)
    self.running = still
    self._fill()
    if self._failed and not self.running:
      raise RuntimeError("\n".join(self._failed))
    return not self.running and not self.pending

  def stop(self) -> None:
    self.pending = []
    stop_children([p for _, _, p in self.running])
    self.running = []


@contextlib.contextmanager
def beside(job):
  """The block runs beside `job` (a Background, or None: nothing), which is then waited for; it
  is stopped however the block or the wait ends."""
  try:
    yield
    if job is not None:
      job.wait()
  finally:
    if job is not None:
      job.stop()


AHEAD_NICENESS = 10  # a compile ahead of its use yields the cores to the work it overlaps


def precompiling(runs: dict, processes: int) -> Background:
  """{workdir: config}: each run's train steps compiled ahead at a lower CPU priority
  (AHEAD_NICENESS), console <workdir>/precompile.log."""
  return Background([(str(w), pathlib.Path(w) / PRECOMPILE_LOG, compile_train_steps,
                      (c.to_dict(),)) for w, c in runs.items()], processes,
                    niceness=AHEAD_NICENESS)
