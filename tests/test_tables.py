"""experiments/tables.py: Table I/II from evaluation folders already written."""

import json
import pathlib
import subprocess
import sys

from bowl_results import bowl_results
from egomimic_jax.eval import report


ROOT = pathlib.Path(__file__).resolve().parents[1]


def _tables(*args):
  return subprocess.run([sys.executable, "-m", "experiments.tables", *args], cwd=ROOT,
                        capture_output=True, text=True, timeout=300)


def test_tables_from_two_folders(tmp_path):
  grid = [bowl_results("act_s0", "act", [0, 0, 1]), bowl_results("ego_s0", "egomimic", [2, 0, 0])]
  scenes = [bowl_results("act_s0", "act", [2, 2, 2]), bowl_results("ego_s0", "egomimic", [4, 6, 0])]
  report.write(tmp_path / "eval_default", grid, dict(scene="default", episodes=3))
  report.write(tmp_path / "eval_collected", scenes, dict(scene="default", episodes=3))
  r = _tables(f"--columns=bowl (default):{tmp_path / 'eval_default'}",
              f"--columns=bowl (training scenes):{tmp_path / 'eval_collected'}",
              f"--out={tmp_path / 'tables'}")
  assert r.returncode == 0, r.stderr[-2000:]
  rows = json.loads((tmp_path / "tables" / "table_i.json").read_text())
  got = {(x["label"], x["column"]): x["points_mean"] for x in rows}
  assert got[("ACT", "bowl (training scenes)")] == 2.0
  assert got[("EgoMimic", "bowl (default)")] == 2 / 3
  md = (tmp_path / "tables" / "table_i.md").read_text()
  assert "bowl (training scenes) points" in md and "| EgoMimic |" in md
  t2 = (tmp_path / "tables" / "table_ii.md").read_text()  # EgoMimic is Table II's first row
  assert "| EgoMimic |" in t2 and "| ACT |" not in t2


def test_tables_refuse_a_folder_that_is_not_an_evaluation(tmp_path):
  r = _tables(f"--columns=bowl:{tmp_path}", f"--out={tmp_path / 'tables'}")
  assert r.returncode != 0 and "has no summary.json (an evaluation folder)" in r.stderr


def _two_sittings(tmp_path, layout_b="grid"):
  """Two evaluation folders of the same 6 episodes (ACT and EgoMimic in one, MimicPlay in the
  other), as two sittings write them; layout_b: the second folder's layout."""
  a = [bowl_results("act_s0", "act", [0, 0, 1, 0, 2, 0]),
       bowl_results("ego_s0", "egomimic", [2, 1, 1, 0, 4, 2])]
  b = [bowl_results("mimic_s0", "mimicplay", [0, 1, 0, 0, 0, 0])]
  info = dict(task="bowl", scene="default", layout="grid", episodes=6, seed=0, episode_s=40.0)
  report.write(tmp_path / "a" / "eval_default", a, info)
  report.write(tmp_path / "b" / "eval_default", b, dict(info, layout=layout_b))
  return tmp_path / "a" / "eval_default", tmp_path / "b" / "eval_default"


def test_a_label_given_twice_pools_two_sittings_into_one_column(tmp_path):
  a, b = _two_sittings(tmp_path)
  out = tmp_path / "tables"
  r = _tables(f"--columns=bowl (default):{a}", f"--columns=bowl (default):{b}", f"--out={out}")
  assert r.returncode == 0, r.stderr[-2000:]
  rows = json.loads((out / "table_i.json").read_text())
  got = {x["label"]: (x["column"], x["points_mean"]) for x in rows}
  assert got == {"ACT": ("bowl (default)", 0.5), "MimicPlay": ("bowl (default)", 1 / 6),
                 "EgoMimic": ("bowl (default)", 10 / 6)}
  # in Table I's row order, later minus earlier, across the two folders: EgoMimic - MimicPlay
  # is +1.5 per episode, EgoMimic ahead in 4 episodes and behind in none
  pairs = {(p["a"], p["b"], p["metric"]): p for p in json.loads((out / "paired.json").read_text())}
  assert set(pairs) == {(x, y, m) for x, y in [("act_s0", "mimic_s0"), ("act_s0", "ego_s0"),
                                                ("mimic_s0", "ego_s0")]
                        for m in ("points", "success")}
  p = pairs[("mimic_s0", "ego_s0", "points")]
  assert p["column"] == "bowl (default)" and p["n"] == 6
  assert abs(p["mean"] - 1.5) < 1e-12 and (p["b_better"], p["a_better"]) == (4, 0)
  assert abs(p["p"] - 2 / 2**4) < 1e-12  # the exact sign test of 4 against 0
  md = (out / "paired.md").read_text()
  assert "## bowl (default)" in md and "| EgoMimic - MimicPlay | points | 6 | +1.50" in md


def test_pooled_folders_must_have_run_the_same_episodes(tmp_path):
  a, b = _two_sittings(tmp_path, layout_b="random")
  r = _tables(f"--columns=bowl (default):{a}", f"--columns=bowl (default):{b}",
              f"--out={tmp_path / 'tables'}")
  assert r.returncode != 0
  assert f"{b / 'summary.json'}: info.layout is 'random', expected 'grid'" in r.stderr
  assert not (tmp_path / "tables" / "table_i.md").exists()


def test_pooling_refuses_a_policy_in_two_folders_and_a_missing_episodes_file(tmp_path):
  from egomimic_jax.eval import pooling

  a, _ = _two_sittings(tmp_path)
  copy = tmp_path / "copy"
  copy.mkdir()
  for name in ("summary.json", "episodes.csv"):
    (copy / name).write_text((a / name).read_text())
  try:
    pooling.load_column([a, copy])
  except ValueError as e:
    assert "policy 'act_s0' is also in" in str(e) and str(a / "episodes.csv") in str(e)
  else:
    raise AssertionError("a policy in two folders was pooled")
  (copy / "episodes.csv").unlink()
  try:
    pooling.load_column([copy])
  except ValueError as e:
    assert f"{copy / 'episodes.csv'}: no such file" in str(e)
  else:
    raise AssertionError("a folder without episodes.csv was read")


def test_tables_drop_an_earlier_paired_file_when_no_pair_is_left(tmp_path):
  from experiments import sweep

  a, b = _two_sittings(tmp_path)
  out = tmp_path / "tables"
  out.mkdir()
  assert "paired" in sweep.write_tables(out, {"bowl (default)": [a, b]})
  assert (out / "paired.csv").exists()
  paths = sweep.write_tables(out, {"bowl (default)": b})  # MimicPlay alone: no pair
  assert "paired" not in paths and not list(out.glob("paired.*"))
