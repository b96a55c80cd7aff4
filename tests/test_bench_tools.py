"""The bench/ tools' own logic: trace_summary on a synthetic GPU trace, bench_physics's solver
variants, the demonstrators and expert_quality's layouts, collect_repeat's comparison and digests,
program_scatters' count."""

import gzip
import importlib.util
import json
import pathlib

import pytest

_BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench"


def _load(name):
  spec = importlib.util.spec_from_file_location(name, _BENCH / f"{name}.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


@pytest.fixture(scope="module")
def trace_summary():
  return _load("trace_summary")


def _trace():
  meta = lambda pid, tid, kind, name: dict(ph="M", pid=pid, tid=tid, name=kind, args=dict(name=name))
  x = lambda pid, tid, name, dur: dict(ph="X", pid=pid, tid=tid, ts=0.0, dur=dur, name=name)
  return dict(traceEvents=[
      meta(1, None, "process_name", "/host:CPU"), meta(1, 5, "thread_name", "python"),
      meta(2, None, "process_name", "/device:GPU:0"),
      meta(2, 7, "thread_name", "Stream #7(Compute)"), meta(2, 8, "thread_name", "XLA Ops"),
      x(1, 5, "python work", 9000.0),                                   # host: not counted
      x(2, 7, "sm90_xmma_fprop_implicit_gemm_bf16", 600.0), x(2, 7, "loop_add_fusion", 100.0),
      x(2, 7, "loop_add_fusion", 100.0), x(2, 7, "input_reduce_fusion_3", 200.0),
      x(2, 8, "convolution.4", 600.0), x(2, 8, "fusion.2", 400.0)])    # derived: not kernels


def test_kernels_are_grouped_and_derived_tracks_kept_apart(trace_summary, tmp_path):
  run = tmp_path / "plugins" / "profile" / "run1"
  run.mkdir(parents=True)
  with gzip.open(run / "perfetto_trace.json.gz", "wt") as f:
    json.dump(_trace(), f)
  out = tmp_path / "summary.json"
  trace_summary.main([str(tmp_path), "--steps", "2", "--out", str(out)])
  s = json.loads(out.read_text())
  assert s["device_ms_per_step"] == pytest.approx(0.5)   # 1000 us of kernels over 2 steps
  assert s["launches_per_step"] == 2
  assert s["classes"]["convolution"]["share"] == pytest.approx(0.6)
  assert s["classes"]["reduction"]["ms_per_step"] == pytest.approx(0.1)
  top = {k["name"]: k for k in s["top"]}
  assert top["loop_add_fusion"]["launches_per_step"] == 1 and top["loop_add_fusion"]["share"] == 0.2
  assert s["xla_ops"]["device_ms_per_step"] == pytest.approx(0.5)


def test_a_cpu_only_trace_is_refused_with_its_path(trace_summary, tmp_path):
  trace = dict(traceEvents=[e for e in _trace()["traceEvents"] if e["pid"] == 1])
  with gzip.open(tmp_path / "perfetto_trace.json.gz", "wt") as f:
    json.dump(trace, f)
  with pytest.raises(SystemExit, match="perfetto_trace.json.gz: no device kernels"):
    trace_summary.main([str(tmp_path)])
  with pytest.raises(SystemExit, match="no perfetto_trace.json.gz"):
    trace_summary.main([str(tmp_path / "empty")])


def test_physics_variants_parse_and_reach_the_mjx_model():
  bench_physics = _load("bench_physics")
  assert bench_physics.parse_variant("it4:iterations=4,ls_iterations=4") == (
      "it4", {"iterations": 4, "ls_iterations": 4})
  name, opts = bench_physics.parse_variant("tol:tolerance=1e-4")
  assert isinstance(opts["tolerance"], float)
  assert bench_physics.parse_variant("c3:max_condim=3,cone=1") == ("c3", {"max_condim": 3, "cone": 1})
  assert bench_physics.parse_variant("p:condim@pad=3") == ("p", {"condim@pad": 3})
  for bad in ("it4", "x:timestep=0.002", "x:nosuchfield=1", "x:iterations", "x:max_condim=5",
              "x:condim@=3", "x:condim@pad=2", "x:max_geom_pairs=a", "x:nocollide@pad=2",
              "x:nocollide@=1"):
    with pytest.raises(SystemExit, match="--opt"):
      bench_physics.parse_variant(bad)

  class Fake:  # the two attributes `with_options` touches
    import mujoco
    mj_model = mujoco.MjModel.from_xml_string(
        "<mujoco><option iterations='6'/><custom><numeric name='max_geom_pairs' data='6'/>"
        "</custom><worldbody><geom size='1' condim='6'/>"
        "<geom name='left_pad' size='1'/><body name='toy'><freejoint name='toy'/>"
        "<geom size='0.1'/></body></worldbody></mujoco>")
    model = None
  env = Fake()
  e = bench_physics.with_options(env, {"iterations": 3, "cone": 1, "max_condim": 4})
  assert e.mj_model.opt.iterations == 3 and env.mj_model.opt.iterations == 6
  assert list(e.mj_model.geom_condim) == [4, 3, 3] and list(env.mj_model.geom_condim) == [6, 3, 3]
  assert int(e.model.opt.iterations) == 3 and int(e.model.opt.cone) == 1
  pads = bench_physics.with_options(env, {"condim@pad": 1})
  assert list(pads.mj_model.geom_condim) == [6, 1, 3]
  damped = bench_physics.with_options(env, bench_physics.parse_variant("r:angdamp@toy=0.002")[1])
  assert list(damped.mj_model.dof_damping) == [0, 0, 0, 0.002, 0.002, 0.002]
  fewer = bench_physics.with_options(
      env, bench_physics.parse_variant("g:max_geom_pairs=4,nocollide@pad=1")[1])
  assert fewer.mj_model.numeric("max_geom_pairs").data[0] == 4
  assert env.mj_model.numeric("max_geom_pairs").data[0] == 6
  assert list(fewer.mj_model.geom_contype) == [1, 0, 1] and list(fewer.mj_model.geom_conaffinity) == [1, 0, 1]
  with pytest.raises(SystemExit, match="no geom name contains 'toy'"):
    bench_physics.with_options(env, {"condim@toy": 3})
  with pytest.raises(SystemExit, match="no free joint's name contains 'bowl'"):
    bench_physics.with_options(env, {"angdamp@bowl": 1.0})


def test_demonstrators_cover_every_task_and_embodiment_and_apply_the_variant(monkeypatch):
  monkeypatch.syspath_prepend(str(_BENCH))  # demonstrators imports bench_physics
  demonstrators = _load("demonstrators")
  assert set(demonstrators._MAKERS) == {(t, e) for t in demonstrators.TASKS
                                        for e in demonstrators.EMBODIMENTS}
  with pytest.raises(ValueError, match="'towels'.*expected a task of"):
    demonstrators.make("towels")
  env, ex = demonstrators.make("bowl", "robot", {"iterations": 3})
  assert int(env.model.opt.iterations) == 3 and ex.env is env


def test_expert_quality_refuses_unknown_layouts_before_building(monkeypatch):
  monkeypatch.syspath_prepend(str(_BENCH))
  expert_quality = _load("expert_quality")
  with pytest.raises(ValueError, match="layout 'rows': expected 'random' or 'grid'"):
    expert_quality.run(1, layout="rows")
  with pytest.raises(ValueError, match="expected --embodiment robot"):
    expert_quality.run(1, embodiment="hand", layout="grid")


@pytest.mark.slow
def test_expert_quality_on_the_grid_reports_each_cell(monkeypatch):
  monkeypatch.syspath_prepend(str(_BENCH))
  expert_quality = _load("expert_quality")
  r = expert_quality.run(3, steps=4, layout="grid")
  assert r["layout"] == "grid" and list(r["points_by_cell"]) == ["bowl0-toy0", "bowl0-toy1",
                                                                 "bowl0-toy2"]
  assert all(len(v) == 1 for v in r["points_by_cell"].values())


def _episode(path, qpos, points=2, pixel=0):
  import h5py
  import numpy as np

  with h5py.File(path, "w") as f:
    f["observations/qpos"] = np.asarray(qpos, np.float32)
    f["observations/qvel"] = np.zeros_like(qpos, np.float32)
    f["action"] = np.zeros_like(qpos, np.float32)
    img = np.zeros((len(qpos), 2, 3, 3), np.uint8)
    img[-1, 0, 0, 0] = pixel
    f["observations/images/cam_high"] = img
    f.attrs["points"] = points


def test_collect_repeat_names_where_two_collections_part(tmp_path):
  import numpy as np

  repeat = _load("collect_repeat")
  qpos = np.zeros((5, 14))
  later = qpos.copy()
  later[3:, 2] = 1e-6  # the runs part at step 3
  for run, q, pts, px in (("a", qpos, 2, 0), ("b", qpos, 2, 0), ("c", later, 4, 9)):
    (tmp_path / run).mkdir()
    _episode(tmp_path / run / "episode_000000.hdf5", qpos, 2)
    _episode(tmp_path / run / "episode_000001.hdf5", q, pts, px)
  same = repeat.compare_collections(tmp_path / "a", tmp_path / "b")
  assert same["identical"] and same["first_qpos_step_differing"] is None
  diff = repeat.compare_collections(tmp_path / "a", tmp_path / "c")
  assert not diff["identical"] and diff["first_qpos_step_differing"] == 3
  assert abs(diff["max_abs"]["observations/qpos"] - 1e-6) < 1e-9
  assert diff["image_pixels_differing"] == 1 and diff["points_b"] == [2, 4]
  (tmp_path / "c" / "episode_000001.hdf5").unlink()
  with pytest.raises(ValueError, match="expected the same files"):
    repeat.compare_collections(tmp_path / "a", tmp_path / "c")


def _recording(root, name, video=b"frames", points=11):
  """A human recording's files as collection_time.hand_episodes finds them (contents made up)."""
  mps = root / f"mps_{name}_vrs" / "hand_tracking"
  mps.mkdir(parents=True)
  (mps / "wrist_and_palm_poses.csv").write_text("tracking_timestamp_us\n1\n")
  (root / f"{name}.mp4").write_bytes(video)
  (root / f"{name}_episode.json").write_text(json.dumps(dict(collection_time_s=21.0,
                                                             points=points)))


def test_collect_repeat_compares_human_recordings_file_by_file(tmp_path):
  repeat = _load("collect_repeat")
  for run, video, pts in (("a", b"x", 11), ("b", b"x", 11), ("c", b"y", 12)):
    _recording(tmp_path / run, "episode_000000")
    _recording(tmp_path / run, "episode_000001", video, pts)
  same = repeat.compare_recordings(tmp_path / "a", tmp_path / "b")
  assert same["identical"] and same["files"] == 6 and same["first_differing_file"] is None
  diff = repeat.compare_recordings(tmp_path / "a", tmp_path / "c")
  assert not diff["identical"] and diff["files_differing"] == 2  # the video and the JSON
  assert diff["first_differing_file"] == "episode_000001.mp4" and diff["points_b"] == [11, 12]
  (tmp_path / "c" / "episode_000001.mp4").unlink()
  with pytest.raises(ValueError, match="expected the same files"):
    repeat.compare_recordings(tmp_path / "a", tmp_path / "c")


def test_collect_repeat_digests_tell_another_machines_runs_apart(tmp_path):
  import numpy as np

  repeat = _load("collect_repeat")
  qpos = np.zeros((5, 14))
  for run, px in (("a", 0), ("b", 0), ("c", 7)):
    (tmp_path / run).mkdir()
    _episode(tmp_path / run / "episode_000000.hdf5", qpos, 2)
    _episode(tmp_path / run / "episode_000001.hdf5", qpos, 2, px)
  da, db, dc = (repeat.digests(tmp_path / r) for r in "abc")
  assert sorted(da) == ["episode_000000.hdf5", "episode_000001.hdf5"] and da == db
  assert dc["episode_000000.hdf5"] == da["episode_000000.hdf5"]
  assert dc["episode_000001.hdf5"] != da["episode_000001.hdf5"]  # one pixel
  for run in ("h1", "h2"):
    _recording(tmp_path / run, "episode_000000")
  hand = repeat.digests(tmp_path / "h1", "hand")
  assert len(hand) == 3 and hand == repeat.digests(tmp_path / "h2", "hand")
  earlier = tmp_path / "earlier.json"
  earlier.write_text(json.dumps(dict(runs=[
      dict(variant="default", repeat=0, rc=0, digests=da),
      dict(variant="nondeterministic", repeat=0, rc=0, digests=da)])))
  now = [dict(variant="default", repeat=0, rc=0, digests=db),
         dict(variant="nondeterministic", repeat=0, rc=0, digests=dc),
         dict(variant="deterministic", repeat=0, rc=0, digests=db)]  # not in the earlier JSON
  rows = repeat.against(now, earlier)
  assert [r["variant"] for r in rows] == ["default", "nondeterministic"]
  assert rows[0]["identical"] and rows[0]["compared"] == 2 and rows[0]["differing"] == 0
  assert not rows[1]["identical"] and rows[1]["first_differing"] == "episode_000001.hdf5"
  old = tmp_path / "old.json"  # a JSON of the bench from before it wrote digests
  old.write_text(json.dumps(dict(runs=[dict(variant="default", repeat=0, rc=0)])))
  with pytest.raises(ValueError, match=r"old.json: runs\[0\].digests"):
    repeat.against(now, old)


@pytest.mark.slow
@pytest.mark.parametrize("embodiment", ["robot", "hand"])
def test_collect_repeat_finds_a_cpu_collection_repeats(tmp_path, embodiment):
  import subprocess
  import sys

  out = tmp_path / "repeat.json"
  r = subprocess.run([sys.executable, str(_BENCH / "collect_repeat.py"), "--config=bowl.py:smoke",
                      "--episodes=1", "--repeats=1", "--variants=nondeterministic,default",
                      f"--embodiment={embodiment}", "--parallel=2",
                      f"--work={tmp_path / 'runs'}", f"--out={out}"],
                     capture_output=True, text=True, timeout=900)
  assert r.returncode == 0, r.stderr[-2000:]
  rows = json.loads(out.read_text())
  assert [r["rc"] for r in rows["runs"]] == [0, 0]
  assert [r["collect_flags"] for r in rows["runs"]] == [["--config.collect.deterministic=False"],
                                                        []]
  (cmp,) = rows["comparisons"]  # the two variants' runs: on the CPU the option changes nothing
  assert cmp["a"] == "nondeterministic #0" and cmp["b"] == "default #0"
  assert cmp["identical"] and cmp["episodes"] == 1
  assert rows["runs"][0]["digests"] == rows["runs"][1]["digests"] != {}
  assert rows["against"] == []
  (again,) = [r for r in _load("collect_repeat").against(rows["runs"], out)
              if r["variant"] == "default"]  # the JSON read back as another machine's
  assert again["identical"] and again["compared"] == len(rows["runs"][1]["digests"])


def test_bench_eval_tells_whether_two_runs_of_its_episodes_ended_alike():
  import numpy as np

  check = _load("bench_eval").repeat_check
  a = dict(points=np.array([[1, 0, 2]]), qpos=np.zeros((1, 3, 14), np.float32),
           blowup=np.zeros((1, 3), bool))
  same = check(a, {k: v.copy() for k, v in a.items()})
  assert same == dict(identical=True, final_qpos_max_abs=0.0, points_differ=0)
  b = {k: v.copy() for k, v in a.items()}
  b["qpos"][0, 1, 4] = -0.25
  b["points"][0, 2] = 1
  diff = check(a, b)
  assert not diff["identical"] and diff["final_qpos_max_abs"] == 0.25
  assert diff["points_differ"] == 1


def test_program_scatters_counts_each_scatter_by_combiner_uniqueness_and_line():
  scat = _load("program_scatters")
  root = "/repo"
  text = "\n".join([
      "func.func @main() {",
      '  %1 = "stablehlo.scatter"(%a, %i, %u) <{indices_are_sorted = false, unique_indices = '
      'false}> ({',
      "  ^bb0(%x: tensor<f32>, %y: tensor<f32>):",
      "    %s = stablehlo.add %x, %y : tensor<f32> loc(#loc9)",
      "    stablehlo.return %s : tensor<f32> loc(#loc9)",
      "  }) : (tensor<4xf32>) -> tensor<4xf32> loc(#loc3)",
      '  %2 = "stablehlo.scatter"(%a, %i, %u) <{unique_indices = true}> ({',
      "  ^bb0(%x: tensor<f32>, %y: tensor<f32>):",
      "    stablehlo.return %y : tensor<f32> loc(#loc9)",
      "  }) : (tensor<4xf32>) -> tensor<4xf32> loc(#loc4)",
      "}",
      '#loc1 = loc("/repo/egomimic_jax/sim/env.py":248:10)',
      '#loc2 = loc("/repo/egomimic_jax/eval/rollout.py":290:5)',
      "#loc3 = loc(callsite(#loc1 at #loc2))",
      '#loc4 = loc("jit(step)/scatter"(#loc2))',
      "#loc9 = loc(unknown)"])
  rows = scat.scatters(text, root)
  assert rows == [dict(combiner="add", unique=False, where="egomimic_jax/sim/env.py:248"),
                  dict(combiner="set", unique=True, where="egomimic_jax/eval/rollout.py:290")]
  assert scat.summary(rows + rows[:1])[0] == dict(combiner="add", unique=False,
                                                  where="egomimic_jax/sim/env.py:248", count=2)
