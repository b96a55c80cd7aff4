"""Where a profiled program's device time goes: the top kernels of a jax.profiler Perfetto trace.

  python bench/trace_summary.py PROFILE_DIR [--top 25] [--steps 5] [--out summary.json]

PROFILE_DIR is what `jax.profiler.trace(dir, create_perfetto_trace=True)` wrote (the benches'
`--profile`); the newest `perfetto_trace.json.gz` under it is read. Device events are those on
tracks whose process name names a GPU (or TPU); each is one kernel launch with its duration
(the derived per-HLO-op track, where the trace has one, is summarized too). Kernels
are grouped by name and by a coarse class (convolution, matmul, reduction, elementwise fusion, copy
or transpose, collective, other), and times are divided by `--steps` for a per-step figure.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
from pathlib import Path

CLASSES = (  # first match wins; kernel names as cuDNN, cuBLAS, CUTLASS and XLA's emitters write them
    ("convolution", re.compile(r"conv|fprop|dgrad|wgrad|xmma_.*(implicit|fprop)|cudnn", re.I)),
    ("matmul", re.compile(r"gemm|cublas|cutlass|sm\d+_xmma|triton_gemm|dot|matmul", re.I)),
    ("collective", re.compile(r"nccl|all_reduce|all-reduce|allreduce|all_gather|reduce_scatter", re.I)),
    ("reduction", re.compile(r"reduc", re.I)),
    ("copy/transpose", re.compile(r"copy|transpose|memcpy|memset|dynamic.update|concatenate", re.I)),
    ("elementwise fusion", re.compile(r"fusion|loop_|input_|wrapped_|triton", re.I)),
)


def classify(name: str) -> str:
  for cls, pat in CLASSES:
    if pat.search(name):
      return cls
  return "other"


def find_trace(root: Path) -> Path:
  found = sorted(root.rglob("perfetto_trace.json.gz"), key=lambda p: p.stat().st_mtime)
  if not found:
    raise SystemExit(f"{root}: no perfetto_trace.json.gz under it (was the trace written with "
                     "create_perfetto_trace=True?)")
  return found[-1]


DERIVED = re.compile(r"xla (ops|modules)|framework|steps|source|launch stats|tensorflow", re.I)


def device_tracks(trace: dict) -> dict[str, list[dict]]:
  """Complete ('X') events of device processes (names with GPU/TPU/device), by thread name.

  A GPU process has one thread per CUDA stream with the kernels, and derived threads that repeat
  the same time per HLO op or per module ("XLA Ops", "XLA Modules"); `DERIVED` tells them apart."""
  events = trace.get("traceEvents", [])
  procs = {e["pid"]: e.get("args", {}).get("name", "") for e in events
           if e.get("ph") == "M" and e.get("name") == "process_name"}
  threads = {(e["pid"], e.get("tid")): e.get("args", {}).get("name", "") for e in events
             if e.get("ph") == "M" and e.get("name") == "thread_name"}
  dev = {pid for pid, n in procs.items() if re.search(r"gpu|tpu|/device:", n, re.I)
         and not re.search(r"host|cpu", n, re.I)}
  tracks = collections.defaultdict(list)
  for e in events:
    if e.get("ph") == "X" and e.get("pid") in dev and "dur" in e:
      tracks[threads.get((e["pid"], e.get("tid")), str(e.get("tid")))].append(e)
  return dict(tracks)


def kernel_events(tracks: dict[str, list[dict]]) -> list[dict]:
  return [e for name, evs in tracks.items() if not DERIVED.search(name) for e in evs]


def summarize(events: list[dict], steps: int, top: int) -> dict:
  by_name = collections.defaultdict(lambda: [0.0, 0])
  by_class = collections.defaultdict(float)
  for e in events:
    by_name[e["name"]][0] += e["dur"]
    by_name[e["name"]][1] += 1
    by_class[classify(e["name"])] += e["dur"]
  total = sum(by_class.values()) or 1.0
  kernels = sorted(by_name.items(), key=lambda kv: -kv[1][0])[:top]
  ms = lambda us: us / 1e3 / max(steps, 1)
  return dict(
      device_ms_per_step=ms(total), launches_per_step=len(events) / max(steps, 1),
      classes={c: dict(ms_per_step=ms(t), share=t / total)
               for c, t in sorted(by_class.items(), key=lambda kv: -kv[1])},
      top=[dict(name=n, cls=classify(n), ms_per_step=ms(t), launches_per_step=c / max(steps, 1),
                share=t / total) for n, (t, c) in kernels])


def print_summary(s: dict, source: str) -> None:
  print(f"{source}: {s['device_ms_per_step']:.2f} ms of device time a step in "
        f"{s['launches_per_step']:.0f} kernel launches")
  for c, v in s["classes"].items():
    print(f"  {c:20s} {v['ms_per_step']:9.3f} ms  {100 * v['share']:5.1f}%")
  print(f"  {'kernel':70s} {'class':18s} {'ms/step':>8s} {'n/step':>7s} {'share':>6s}")
  for k in s["top"]:
    print(f"  {k['name'][:70]:70s} {k['cls']:18s} {k['ms_per_step']:8.3f} "
          f"{k['launches_per_step']:7.1f} {100 * k['share']:5.1f}%")


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("profile_dir")
  p.add_argument("--steps", type=int, default=1, help="profiled steps (per-step figures)")
  p.add_argument("--top", type=int, default=25)
  p.add_argument("--out", default="")
  a = p.parse_args(argv)
  path = find_trace(Path(a.profile_dir))
  with gzip.open(path, "rt") as f:
    trace = json.load(f)
  tracks = device_tracks(trace)
  events = kernel_events(tracks)
  if not events:
    sys.exit(f"{path}: no device kernels (a CPU-only trace has none); tracks: {sorted(tracks)}")
  ms = lambda evs: sum(e["dur"] for e in evs) / 1e3 / max(a.steps, 1)
  print("device tracks (ms a step): " + ", ".join(f"{n} {ms(e):.2f}" for n, e in tracks.items()))
  s = summarize(events, a.steps, a.top)
  print_summary(s, str(path))
  ops = [e for n, evs in tracks.items() if re.search(r"xla ops", n, re.I) for e in evs]
  if ops:
    s["xla_ops"] = summarize(ops, a.steps, a.top)
    print_summary(s["xla_ops"], "by HLO op")
  if a.out:
    Path(a.out).write_text(json.dumps(dict(source=str(path), **s), indent=1))


if __name__ == "__main__":
  main()
