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
