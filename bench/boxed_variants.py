"""Variants of a program, each compiled and timed in a process of its own with its own time box.

A compile that takes minutes costs only its box, and XLA's HLO of chosen variants can be written
out (`--xla_dump_to`; the optimized module is written before code generation, so a variant whose
compile outlasts its box still leaves the fused program it was compiling). Used by
bench_collect_render.py (the robot collection's cameras) and bench_record_compile.py (the human
recorder's programs).

A bench adds the common flags (`add_arguments`) and hands its parsed flags to `main`, which in the
child (`--variant=NAME`) prints `RESULT {json}` of the bench's child(a) and otherwise runs the
variants: for each name `python script *child_args --variant=name` (`run`), whose stdout's last
`RESULT` line is the row.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser, variants: tuple, timeout: float) -> None:
  """The flags every boxed-variant bench takes (its own come beside them)."""
  p.add_argument("--variants", default="all", help=f"comma-separated of {', '.join(variants)}")
  p.add_argument("--timeout", type=float, default=timeout, help="seconds per variant")
  p.add_argument("--parallel", type=int, default=1, help="variants run at once")
  p.add_argument("--iters", type=int, default=3, help="timed calls after a warm-up")
  p.add_argument("--out", default="", help="JSON {meta, rows}, rewritten as each variant ends")
  p.add_argument("--dump", default="", help="comma-separated variants whose HLO is written out")
  p.add_argument("--dump_dir", default="xla_dump", help="HLO of --dump's variants: DIR/<variant>/")
  p.add_argument("--variant", default="", help=argparse.SUPPRESS)  # the child's one variant


def main(p, a, script, child, variants: tuple, child_args: list, show=None, module_re=".*",
         **meta) -> int:
  """The bench's whole run from its parsed flags `a`: the child's one variant (child(a) -> row),
  or every variant asked, meta (device, jax, host, date and the bench's own) beside the rows."""
  if a.variant:
    print("RESULT " + json.dumps(child(a)), flush=True)
    return 0
  names = variants if a.variants == "all" else tuple(a.variants.split(","))
  dump = tuple(v for v in a.dump.split(",") if v)
  check_names(p, names, variants, dump)
  import jax  # noqa: PLC0415

  dev = jax.devices()[0]
  meta = dict(device=getattr(dev, "device_kind", str(dev)), backend=dev.platform,
              jax=jax.__version__, host=platform.node(), date=time.strftime("%Y-%m-%d"), **meta)
  run(script, names, [*child_args, f"--iters={a.iters}"], timeout=a.timeout, meta=meta,
      out=a.out, dump=dump, dump_dir=a.dump_dir, module_re=module_re, parallel=a.parallel,
      show=show)
  return 0


def time_program(fn, args, iters: int) -> dict:
  """{lower_s, compile_s, call_s} of a jitted fn(*args): tracing, XLA's compile, then the median
  of `iters` calls after one warm-up, each blocked until ready."""
  import jax  # noqa: PLC0415

  t0 = time.perf_counter()
  lowered = fn.lower(*args)
  t1 = time.perf_counter()
  compiled = lowered.compile()
  t2 = time.perf_counter()
  jax.block_until_ready(compiled(*args))
  times = []
  for _ in range(iters):
    s = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    times.append(time.perf_counter() - s)
  return dict(lower_s=t1 - t0, compile_s=t2 - t1, call_s=statistics.median(times))


def check_names(parser, names: tuple, known: tuple, dump: tuple) -> None:
  """parser.error (exit 2) for a variant not in `known` or a dumped one not among `names`."""
  bad = [n for n in names if n not in known]
  if bad:
    parser.error(f"--variants: unknown {bad}; expected some of {', '.join(known)}")
  bad = [n for n in dump if n not in names]
  if bad:
    parser.error(f"--dump: {bad} not among --variants {', '.join(names)}")


def _one(script, name, child_args, timeout, env) -> dict:
  cmd = [sys.executable, str(script), *child_args, f"--variant={name}"]
  t0 = time.perf_counter()
  try:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    found = [ln[7:] for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    row = (json.loads(found[-1]) if found else
           dict(variant=name, error=f"exit {out.returncode}: {out.stderr[-600:]}"))
  except subprocess.TimeoutExpired:
    row = dict(variant=name, error=f"not done in its {timeout:.0f} s box")
  row["process_s"] = time.perf_counter() - t0
  return row


def run(script, names, child_args, *, timeout: float, meta: dict, out: str = "",
        dump: tuple = (), dump_dir: str = "xla_dump", module_re: str = ".*",
        parallel: int = 1, show=None) -> list[dict]:
  """Rows (one per name, in order) of the variants run `parallel` at a time; the JSON
  {meta, rows} rewritten at `out` as each ends; show(row) prints one.

  With parallel > 1 the processes share the device: each may take 0.9 / parallel of its memory
  (XLA_PYTHON_CLIENT_MEM_FRACTION), and a compile's time can grow with the host's other work.
  """
  rows: dict[str, dict] = {}
  meta = dict(meta, parallel=parallel)

  def env_for(name):
    env = dict(os.environ)
    if parallel > 1:
      env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{0.9 / parallel:.2f}"
    if name in dump:
      flags = (f"--xla_dump_to={Path(dump_dir) / name} --xla_dump_hlo_as_text "
               f"--xla_dump_hlo_module_re={module_re}")
      env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {flags}".strip()
    return env

  def finish(row):
    rows[row["variant"]] = row
    if show is not None:
      show(row)
    if out:
      done = [rows[n] for n in names if n in rows]
      Path(out).write_text(json.dumps(dict(meta=meta, rows=done), indent=1))

  with ThreadPoolExecutor(max(1, parallel)) as pool:
    futures = [pool.submit(_one, script, n, child_args, timeout, env_for(n)) for n in names]
    for f in as_completed(futures):  # each written as it ends: a box cut short keeps the rest
      finish(f.result())
  return [rows[n] for n in names]
