"""Evaluation without simulation: conditions, chunk execution, reports, videos, plots."""

import csv
import json

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bowl_results import bowl_results
from egomimic_jax.eval import conditions, plots, policies, report, rollout, video
from egomimic_jax.sim import env as env_lib


# ---- conditions ---------------------------------------------------------------------------------

def test_grid_is_valid_and_has_nine_cells():
  conditions.check_grid(conditions.BOWL_GRID)
  assert conditions.BOWL_GRID.cells.shape == (9, 2, 2)
  c = conditions.make(45)
  assert len(set(c.labels)) == 9 and all(c.labels.count(l) == 5 for l in set(c.labels))
  np.testing.assert_array_equal(c.layouts[9], c.layouts[0])


def test_conditions_prefix_and_random():
  a, b = conditions.make(5, seed=3), conditions.make(12, seed=3)
  np.testing.assert_array_equal(jax.random.key_data(a.keys), jax.random.key_data(b.keys[:5]))
  r = conditions.make(4, layout="random")
  assert np.all(np.isnan(r.layouts)) and r.labels == ("random",) * 4
  with pytest.raises(ValueError, match="layout 'rows'"):
    conditions.make(4, layout="rows")


def test_bad_grid_names_the_cell():
  bad = conditions.Grid(bowl_spots=((0.30, -0.30),), toy_spots=((0.36, -0.22),))
  with pytest.raises(ValueError, match=r"grid cell 0 \(bowl0-toy0\): bowl and toy"):
    conditions.check_grid(bad)


# ---- chunk execution ----------------------------------------------------------------------------

def test_chunk_offsets_follow_the_loader():
  np.testing.assert_array_equal(policies.chunk_offsets(100), 2 * np.arange(100))
  # The loader keeps stored steps arange(8) * 100 // 8 of the 25 Hz chunk.
  np.testing.assert_array_equal(policies.chunk_offsets(8), 2 * (np.arange(8) * 100 // 8))


def test_interpolation_between_chunk_steps():
  chunk = jnp.arange(5 * 14, dtype=jnp.float32).reshape(5, 14)
  off = policies.chunk_offsets(100)[:5]
  at = lambda d: np.asarray(rollout.interpolate(chunk, off, jnp.int32(d)))
  np.testing.assert_allclose(at(0), chunk[0])
  np.testing.assert_allclose(at(2), chunk[1])
  np.testing.assert_allclose(at(3), (chunk[1] + chunk[2]) / 2)
  np.testing.assert_allclose(at(20), chunk[4])  # held past the end


def test_buffered_action_and_ensembling():
  off = policies.chunk_offsets(100)
  chunks = jnp.stack([jnp.full((100, 14), 1.0), jnp.full((100, 14), 3.0)])  # oldest first
  t0, valid = jnp.array([0, 50]), jnp.array([True, True])
  newest = rollout.buffered_action(chunks, t0, valid, 60, off, 100)
  np.testing.assert_allclose(newest, 3.0)
  k = 0.5
  mean = rollout.buffered_action(chunks, t0, valid, 60, off, 100, ensemble=True, k=k)
  w = np.exp(-k * np.arange(2))
  np.testing.assert_allclose(mean, (w[0] * 1 + w[1] * 3) / w.sum(), rtol=1e-6)
  # Past execute_steps an old chunk no longer counts; an invalid slot never does.
  late = rollout.buffered_action(chunks, t0, valid, 120, off, 100, ensemble=True, k=k)
  np.testing.assert_allclose(late, 3.0)
  empty = rollout.buffered_action(chunks, t0, jnp.array([False, True]), 60, off, 100, True, k)
  np.testing.assert_allclose(empty, 3.0)


def test_timing_checks_name_the_field():
  cfg = env_lib.EnvConfig(episode_s=6.0)
  t = rollout.timing(rollout.RolloutConfig(), cfg, 100)
  assert (t.infer_steps, t.execute_steps, t.infers, t.buffer) == (50, 50, 6, 1)
  assert t.segments * t.segment_infers == t.infers
  with pytest.raises(ValueError, match="execute_s=0.5 is shorter than infer_every_s=1.0"):
    rollout.timing(rollout.RolloutConfig(execute_s=0.5), cfg, 100)
  with pytest.raises(ValueError, match="infer_every_s=0.013"):
    rollout.timing(rollout.RolloutConfig(infer_every_s=0.013), cfg, 100)
  ens = rollout.timing(rollout.RolloutConfig(infer_every_s=0.2, execute_s=1.0), cfg, 100)
  assert ens.buffer == 5


# ---- reports ------------------------------------------------------------------------------------

def test_summary_counts_blowups_as_failures():
  r = bowl_results("p", "act", [6, 6, 0, 2, 1, 4], blowup=[False, True] + [False] * 4)
  s = report.summarize(r)
  assert s["points_mean"] == pytest.approx((6 + 0 + 0 + 2 + 1 + 4) / 6)
  assert s["blowups"] == 1
  assert s["success_rate"] == pytest.approx(3 / 6)  # 6, 2, 4: >= 2 points, the blow-up is not
  assert s["filled_rate"] == pytest.approx(4 / 6)
  assert s["per_condition"]["b"]["n"] == 2 and s["per_condition"]["b"]["blowups"] == 1
  assert s["points_lo"] <= s["points_mean"] <= s["points_hi"]


def test_report_files_are_written_and_readable(tmp_path):
  results = [bowl_results("act_s0", "act", [0, 1, 2, 0, 0, 3]),
             bowl_results("ego_s0", "egomimic", [4, 6, 5, 2, 6, 4]),
             bowl_results("ego_noline", "no_line", [2, 4, 1, 0, 2, 3])]
  paths = report.write(tmp_path, results, dict(scene="default", episodes=6, wall_s=1.5))
  summary = json.loads(paths["summary"].read_text())
  assert [p["name"] for p in summary["policies"]] == ["act_s0", "ego_s0", "ego_noline"]
  with open(paths["episodes"]) as f:
    rows = list(csv.DictReader(f))
  assert len(rows) == 18 and rows[7]["points"] == "6"
  t1 = (tmp_path / "table_i.md").read_text()
  assert "| ACT |" in t1 and "| EgoMimic |" in t1 and "MimicPlay" not in t1
  t2 = json.loads((tmp_path / "table_ii.json").read_text())
  assert {r["label"] for r in t2} == {"EgoMimic", "w/o line"}
  with open(tmp_path / "table_i.csv") as f:
    rec = {r["method"]: r for r in csv.DictReader(f)}
  assert float(rec["egomimic"]["points_mean"]) == pytest.approx(27 / 6)
  page = paths["report"].read_text()
  assert "Table I" in page and "Table II" in page and "Per condition" in page


def test_method_table_pools_seeds():
  a, b = bowl_results("e0", "egomimic", [6, 6, 6]), bowl_results("e1", "egomimic", [0, 0, 0])
  cells, records = report.method_table({"bowl": [a, b], "bowl (new)": [a]})
  assert len(cells) == 1 and records[0]["n"] == 6 and records[0]["points_mean"] == 3.0
  assert records[1]["column"] == "bowl (new)" and records[1]["points_mean"] == 6.0


def test_video_roundtrip_with_drawn_path(tmp_path):
  F, I = 10, 2
  frames = np.full((F, 48, 64, 3), 90, np.uint8)
  home = np.asarray(env_lib.make().home_q14)
  rec = dict(episode=0, frames=frames, frame_points=np.zeros(F, int), frame_t=np.arange(F) * 5,
             chunks=np.broadcast_to(home, (I, 8, 14)).copy(), infer_t=np.array([0, 25]),
             inputs=np.zeros((I, 48, 64, 3), np.uint8))
  from egomimic_jax.eval import observation
  T, K = observation.calibration(env_lib.make(), (48, 64))
  path = video.write_rollout(tmp_path / "v.mp4", rec, T, K, policies.chunk_offsets(8), 50)
  back = video.read_mp4(path)
  assert back.shape == (F, 48, 128, 3)
  # The home pose's TCPs are in view: the drawn targets change pixels of the camera half.
  assert np.abs(back[:, :, :64].astype(int) - 90).max() > 100


def test_plots_are_pngs(tmp_path):
  pytest.importorskip("matplotlib")
  s = [report.summarize(bowl_results(n, "egomimic", p)) for n, p in
       (("a", [1, 2, 3]), ("b", [4, 5, 6]))]
  bars = plots.points_bars(s, tmp_path / "points.png")
  curve = plots.scaling_curve([(0.0, s[0]), (1.0, s[1])], tmp_path / "scaling.png",
                              reference=("ACT 3 h", s[0]))
  for p in (bars, curve):
    img = cv2.imread(str(p))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100


def test_scaling_table_and_curve(tmp_path):
  from experiments import scaling

  runs = [dict(name="act_robot3h_s0", method="act", robot_h=3.0, human_h=0.0, points=[1, 2, 0]),
          dict(name="ego_h0", method="egomimic_no_human", robot_h=2.0, human_h=0.0, points=[1, 1, 0]),
          dict(name="ego_h1_s0", method="egomimic", robot_h=2.0, human_h=1.0, points=[4, 3, 5]),
          dict(name="ego_h1_s1", method="egomimic", robot_h=2.0, human_h=1.0, points=[6, 3, 5])]
  report.write(tmp_path / "eval", [bowl_results(r["name"], r["method"], r["points"]) for r in runs], {})
  paths = scaling.write_outputs(tmp_path, runs, tmp_path / "eval")
  rows = json.loads((tmp_path / "scaling.json").read_text())
  assert [(r["method"], r["human_hours"], r["seeds"]) for r in rows] == [
      ("act", 0.0, 1), ("egomimic_no_human", 0.0, 1), ("egomimic", 1.0, 2)]
  assert rows[2]["points_mean"] == pytest.approx(26 / 6)
  assert "| act | 3.00 |" in paths["table"].read_text()
  # The curve needs the optional `plots` extra (matplotlib); without it only the tables are written.
  pytest.importorskip("matplotlib")
  png = paths["png"]
  assert png == tmp_path / "scaling.png" and png.stat().st_size > 0
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  img = cv2.imread(str(png))
  assert img is not None and img.shape[0] > 100 and img.shape[1] > 100
