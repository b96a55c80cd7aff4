"""Does a collection repeat? The same collection in fresh processes, compared file by file.

  python bench/collect_repeat.py --config=bowl.py:quick --episodes 8 --repeats 2 \
      --variants nondeterministic,default,deterministic --parallel 6 --out collect_repeat.json

Two sittings of `bowl.py:quick` on one kind of GPU (NVIDIA H200, same driver and jax,
2026-12-25) collected the same seed's 64 demonstrations with 5.12 and 5.28 teleoperator points per
episode: the same scenes, different trajectories. On the CPU a collection repeats exactly
(tests/test_collect.py). This bench runs `experiments.collect --embodiment=robot` (or, with
`--embodiment hand`, the human recorder) `--repeats` times per variant, each run in its own
process with its own empty compilation cache (so each compiles and autotunes as a new machine
would), then compares every run with its variant's first and the variants' first runs with each
other:

  default                    the config as it is (collect.deterministic: the collection's programs
                             compiled with XLA's deterministic ops, egomimic_jax/repeatable.py)
  nondeterministic           --config.collect.deterministic=False: XLA's default kernels (every
                             collection before 2026-12-25)
  deterministic              that, with --xla_gpu_deterministic_ops=true for the whole process
                             (XLA_FLAGS: XLA's GPU ops without atomics, scatter-adds and
                             reductions in a fixed order)
  deterministic_noautotune   the same and --xla_gpu_autotune_level=0 (no timing-based choice
                             between kernels that round differently)

Per comparison: whether every episode file is equal, the largest absolute difference of qpos,
qvel and action, the number of differing image pixels, the first control step at which any
episode's qpos differs, and both runs' points per episode (human recordings: every file of each
recording byte for byte, how many differ and the first, and the points); per run: its wall time
and exit status (the price of a variant) and the digests of what it wrote (`digests`: one per
robot episode over its arrays and points, one per file of a human recording), so that a later
sitting on another machine can ask whether its runs wrote the same (`--against EARLIER.json`:
each variant's first run against the earlier JSON's, digest by digest). The flags are XLA:GPU's;
on the CPU they change nothing. Runs that share the device take `--parallel` slices of its memory
(XLA_PYTHON_CLIENT_MEM_FRACTION).
On one H200 (2026-12-25, suite part 28, before collect.deterministic existed: its "default" was
today's nondeterministic) two plain runs differed from control step 58 on and two runs of each
flag variant wrote the same files, 4% slower (docs/PERFORMANCE.md, "Does a collection repeat").
In a later H200 sitting that day (parts 28 and 31) the default's two runs wrote the same episodes
(robot: 8, 6% slower than nondeterministic, with the process-wide flag's points of the morning;
hand: 4 recordings, 28 files, 2% slower) and the nondeterministic runs did not ("A tenth sitting").
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # data_pipelines, for the recordings' names
_PLAIN = ["--config.collect.deterministic=False"]  # XLA's default kernels in the programs
VARIANTS = {  # name: (XLA_FLAGS added, experiments.collect flags added)
    "default": ("", []),
    "nondeterministic": ("", _PLAIN),
    "deterministic": ("--xla_gpu_deterministic_ops=true", _PLAIN),
    "deterministic_noautotune": ("--xla_gpu_deterministic_ops=true --xla_gpu_autotune_level=0",
                                 _PLAIN),
}
VECTORS = ("observations/qpos", "observations/qvel", "action")
IMAGES = ("observations/images/cam_high", "observations/images/cam_left_wrist",
          "observations/images/cam_right_wrist")


def read_episode(path) -> dict:
  """One ALOHA HDF5 episode -> {dataset: array} of VECTORS and IMAGES, and its points attr."""
  import h5py  # noqa: PLC0415

  with h5py.File(path, "r") as f:
    out = {k: f[k][()] for k in VECTORS + IMAGES if k in f}
    out["points"] = int(f.attrs.get("points", -1))
  return out


def compare_collections(a, b) -> dict:
  """Two collection folders of the same episodes -> how they differ (see the module doc).
  ValueError when their episode files differ in name."""
  a, b = Path(a), Path(b)
  names = sorted(p.name for p in a.glob("*.hdf5"))
  other = sorted(p.name for p in b.glob("*.hdf5"))
  if names != other or not names:
    raise ValueError(f"{a} holds episodes {names}, {b} holds {other}: expected the same files")
  max_abs = {k: 0.0 for k in VECTORS}
  pixels, first_step, points_a, points_b = 0, None, [], []
  for n in names:
    ea, eb = read_episode(a / n), read_episode(b / n)
    points_a.append(ea["points"])
    points_b.append(eb["points"])
    for k in VECTORS:
      if ea[k].shape != eb[k].shape:
        raise ValueError(f"{a / n} and {b / n}: {k} of shapes {ea[k].shape} and {eb[k].shape}")
      d = np.abs(ea[k].astype(np.float64) - eb[k].astype(np.float64))
      max_abs[k] = max(max_abs[k], float(d.max(initial=0.0)))
      if k == "observations/qpos":
        rows = np.flatnonzero(d.max(axis=1) > 0)
        if rows.size:
          first_step = int(rows[0]) if first_step is None else min(first_step, int(rows[0]))
    for k in IMAGES:
      if k in ea and k in eb:
        pixels += int(np.any(ea[k] != eb[k], axis=-1).sum())
  identical = pixels == 0 and all(v == 0.0 for v in max_abs.values()) and points_a == points_b
  return dict(episodes=len(names), identical=identical, max_abs=max_abs,
              image_pixels_differing=pixels, first_qpos_step_differing=first_step,
              points_a=points_a, points_b=points_b,
              points_mean_a=float(np.mean(points_a)), points_mean_b=float(np.mean(points_b)))


def _files(episode, root: Path) -> list[str]:
  """Every file of a collection_time.Episode (its folders walked), relative to `root`."""
  out = []
  for p in episode.paths:
    out += sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
  return [str(f.relative_to(root)) for f in out]


def compare_recordings(a, b, digests_a: dict | None = None, digests_b: dict | None = None) -> dict:
  """Two folders of the same human recordings (experiments.collect --embodiment=hand) -> how they
  differ: every file of each recording (MPS CSVs, calibration, the RGB video, the episode JSON)
  compared byte for byte (by the sha256 of `digests`, given when a run's are at hand, so each
  run's files are read once), and each recording's points. ValueError when their recordings or
  files differ in name."""
  from data_pipelines import collection_time  # noqa: PLC0415

  a, b = Path(a), Path(b)
  ea, eb = collection_time.hand_episodes(a), collection_time.hand_episodes(b)
  if [e.name for e in ea] != [e.name for e in eb] or not ea:
    raise ValueError(f"{a} holds recordings {[e.name for e in ea]}, {b} holds "
                     f"{[e.name for e in eb]}: expected the same recordings")
  da = digests(a, "hand") if digests_a is None else digests_a
  db = digests(b, "hand") if digests_b is None else digests_b
  files = differing = 0
  first, points_a, points_b = None, [], []
  for x, y in zip(ea, eb):
    fa, fb = _files(x, a), _files(y, b)
    if fa != fb:
      raise ValueError(f"recording {x.name}: {a} holds files {fa}, {b} holds {fb}: expected the "
                       "same files")
    for f in fa:
      files += 1
      if da[f] != db[f]:
        differing += 1
        first = first or f
    for pts, root in ((points_a, a), (points_b, b)):
      pts.append(int(json.loads((root / f"{x.name}_episode.json").read_text()).get("points", -1)))
  return dict(episodes=len(ea), identical=differing == 0, files=files, files_differing=differing,
              first_differing_file=first, points_a=points_a, points_b=points_b,
              points_mean_a=float(np.mean(points_a)), points_mean_b=float(np.mean(points_b)))


def digests(folder, embodiment: str = "robot") -> dict:
  """{name: sha256 hex} of a run's contents, to compare runs of different machines without their
  files: robot, one per episode file over its VECTORS and IMAGES arrays (name, dtype, shape,
  bytes) and its points, so HDF5's container bytes do not count; hand, one per file of every
  recording (relative path), as compare_recordings compares them."""
  folder = Path(folder)
  out = {}
  if embodiment == "robot":
    for f in sorted(folder.glob("*.hdf5")):
      ep, h = read_episode(f), hashlib.sha256()
      for k in sorted(k for k in ep if k != "points"):
        a = np.ascontiguousarray(ep[k])
        h.update(f"{k} {a.dtype.str} {a.shape}".encode())
        h.update(a.tobytes())
      h.update(f"points {ep['points']}".encode())
      out[f.name] = h.hexdigest()
    return out
  from data_pipelines import collection_time  # noqa: PLC0415

  for e in collection_time.hand_episodes(folder):
    for f in _files(e, folder):
      out[f] = hashlib.sha256((folder / f).read_bytes()).hexdigest()
  return out


def compare_digests(new: dict, old: dict) -> dict:
  """Two runs' digests ({name: hex}) -> how many names both have, how many of those differ, the
  first that does, and the names only one of them has."""
  both = sorted(set(new) & set(old))
  differing = [n for n in both if new[n] != old[n]]
  return dict(compared=len(both), differing=len(differing),
              first_differing=differing[0] if differing else None,
              only_new=sorted(set(new) - set(old)), only_old=sorted(set(old) - set(new)),
              identical=bool(both) and not differing and set(new) == set(old))


def against(runs: list, path) -> list:
  """This sitting's runs against an earlier JSON of this bench (another machine's): each variant's
  first run against the earlier one's first run of the same variant -> one row per variant both
  have. ValueError naming the file and field when the earlier JSON carries no digests."""
  old = json.loads(Path(path).read_text())
  first = {}
  for i, r in enumerate(old.get("runs", [])):
    if r.get("repeat") == 0 and r.get("rc") == 0:
      if not isinstance(r.get("digests"), dict):
        raise ValueError(f"{path}: runs[{i}].digests: expected the per-episode digests this "
                         "bench writes (an older JSON has none)")
      first[r["variant"]] = r["digests"]
  rows = []
  for r in runs:
    if r["repeat"] == 0 and r.get("digests") and r["variant"] in first:
      rows.append(dict(variant=r["variant"], against=str(path),
                       **compare_digests(r["digests"], first[r["variant"]])))
  return rows


def collect(config: str, episodes: int, out: Path, variant: tuple, parallel: int,
            timeout: float, extra: list, embodiment: str = "robot") -> dict:
  """One robot collection in a fresh process with its own empty compilation cache -> its row.
  variant: (XLA_FLAGS added, experiments.collect flags added), as VARIANTS' values."""
  flags, collect_flags = variant
  env = dict(os.environ)
  env["XLA_FLAGS"] = " ".join(x for x in (env.get("XLA_FLAGS", ""), flags) if x)
  env["JAX_COMPILATION_CACHE_DIR"] = str(out.parent / f"{out.name}_cache")
  env["PYTHONPATH"] = os.pathsep.join(x for x in (str(ROOT), env.get("PYTHONPATH", "")) if x)
  if parallel > 1:
    env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{min(0.75, 0.9 / parallel):.3f}"
  batch = "collect.batch" if embodiment == "robot" else "collect.hand.batch"
  cmd = [sys.executable, "-m", "experiments.collect", f"--config={config}",
         f"--embodiment={embodiment}", f"--episodes={episodes}", f"--config.{batch}={episodes}",
         f"--out={out}", *collect_flags, *extra]
  t0 = time.perf_counter()
  try:
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    rc, tail = r.returncode, (r.stdout + r.stderr)[-1500:]
  except subprocess.TimeoutExpired as e:
    rc, tail = "timeout", str(e.stderr or "")[-1500:]
  return dict(dir=str(out), flags=flags, collect_flags=list(collect_flags), rc=rc,
              wall_s=round(time.perf_counter() - t0, 1), tail=tail if rc != 0 else "")


def main() -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", default="bowl.py:quick")
  p.add_argument("--episodes", type=int, default=8, help="episodes per run (one batch)")
  p.add_argument("--embodiment", default="robot", choices=("robot", "hand"),
                 help="robot demonstrations (HDF5 compared array by array) or human recordings "
                 "(compared file by file)")
  p.add_argument("--repeats", type=int, default=2, help="runs per variant")
  p.add_argument("--variants", default="nondeterministic,default",
                 help=f"comma-separated of {', '.join(VARIANTS)}")
  p.add_argument("--parallel", type=int, default=1, help="runs at once")
  p.add_argument("--timeout", type=float, default=600.0, help="seconds per run")
  p.add_argument("--work", default="", help="folder for the runs (default: a temporary one)")
  p.add_argument("--out", default="", help="JSON {meta, runs, comparisons, against}")
  p.add_argument("--against", default="",
                 help="an earlier JSON of this bench (another machine's): each variant's first "
                 "run compared with its first run there, digest by digest")
  p.add_argument("extra", nargs="*", help="more experiments.collect flags (after --)")
  a = p.parse_args()
  names = a.variants.split(",")
  bad = [n for n in names if n not in VARIANTS]
  if bad or a.repeats < 1 or a.episodes < 1:
    p.error(f"--variants: unknown {bad} (known: {', '.join(VARIANTS)}); --repeats and "
            "--episodes: at least 1")
  if a.against:
    against([], a.against)  # an unreadable or digest-less earlier JSON fails before any run
  work = Path(a.work or tempfile.mkdtemp(prefix="collect_repeat_"))
  work.mkdir(parents=True, exist_ok=True)
  jobs = [(v, i, work / f"{v}_{i}") for v in names for i in range(a.repeats)]
  print(f"{len(jobs)} collections of {a.episodes} episodes ({a.config}), {a.parallel} at once, "
        f"in {work}", flush=True)
  with ThreadPoolExecutor(max(1, a.parallel)) as pool:
    futs = {(v, i): pool.submit(collect, a.config, a.episodes, d, VARIANTS[v], a.parallel,
                                a.timeout, a.extra, a.embodiment) for v, i, d in jobs}
    runs = {}
    for key, fut in futs.items():
      runs[key] = dict(variant=key[0], repeat=key[1], **fut.result())
      if runs[key]["rc"] == 0:
        runs[key]["digests"] = digests(runs[key]["dir"], a.embodiment)
      print(f"{key[0]} #{key[1]}: rc {runs[key]['rc']}, {runs[key]['wall_s']} s", flush=True)
  ok = {k for k, r in runs.items() if r["rc"] == 0}
  pairs = [((v, 0), (v, i)) for v in names for i in range(1, a.repeats)]
  pairs += [((v, 0), (w, 0)) for i, v in enumerate(names) for w in names[i + 1:]]
  comparisons = []
  for x, y in pairs:
    row = dict(a=f"{x[0]} #{x[1]}", b=f"{y[0]} #{y[1]}")
    if x in ok and y in ok:
      if a.embodiment == "robot":
        row.update(compare_collections(runs[x]["dir"], runs[y]["dir"]))
        where = (f"qpos max {row['max_abs']['observations/qpos']:.3g}, first differing step "
                 f"{row['first_qpos_step_differing']}")
      else:
        row.update(compare_recordings(runs[x]["dir"], runs[y]["dir"], runs[x]["digests"],
                                      runs[y]["digests"]))
        where = (f"{row['files_differing']} of {row['files']} files differ, first "
                 f"{row['first_differing_file']}")
      print(f"{row['a']} vs {row['b']}: identical {row['identical']}, {where}, points "
            f"{row['points_mean_a']:.2f} / {row['points_mean_b']:.2f}", flush=True)
    else:
      row["skipped"] = "a run failed"
    comparisons.append(row)
  earlier = against(list(runs.values()), a.against) if a.against else []
  for row in earlier:
    print(f"{row['variant']} #0 vs {row['against']}: identical {row['identical']}, "
          f"{row['differing']} of {row['compared']} differ, first {row['first_differing']}",
          flush=True)
  import jax  # noqa: PLC0415 (after the children: this process takes no device memory before)

  dev = jax.devices()[0]
  meta = dict(device=getattr(dev, "device_kind", str(dev)), backend=dev.platform,
              jax=jax.__version__, host=platform.node(), date=time.strftime("%Y-%m-%d"),
              config=a.config, embodiment=a.embodiment, episodes=a.episodes,
              repeats=a.repeats)
  if a.out:
    tmp = Path(a.out + ".tmp")
    tmp.write_text(json.dumps(dict(meta=meta, runs=list(runs.values()),
                                   comparisons=comparisons, against=earlier), indent=1))
    os.replace(tmp, a.out)
  return 0 if len(ok) == len(runs) else 1


if __name__ == "__main__":
  sys.exit(main())
