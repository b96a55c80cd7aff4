"""metrics.jsonl read back as curves (resumes folded in, cut lines), and the training-curve PNG."""

import json

import numpy as np
import pytest

from egomimic_jax.train import loop, metrics_file


def _write(path, records, tail=""):
  path.write_text("".join(json.dumps(r) + "\n" for r in records) + tail)


def _rec(stage, step, loss, **kw):
  return dict(stage=stage, step=step, loss=loss, lr=3e-4, note="text is skipped", **kw)


def test_a_resumed_run_reads_as_one_curve_the_last_line_winning(tmp_path):
  run = tmp_path / "run"
  run.mkdir()
  _write(run / "metrics.jsonl", [
      _rec("planner", 50, 3.0), _rec("planner", 100, 2.0, **{"hand/l1_pose": 0.5}),
      # killed after the checkpoint at 50; the resume logs 100 again, then goes on
      _rec("planner", 100, 1.5, **{"hand/l1_pose": 0.4}), _rec("planner", 150, 1.0),
      _rec("lowlevel", 50, 9.0)], tail='{"stage": "lowlevel", "step": 100, "lo')
  curves = metrics_file.read_metrics(run)
  assert list(curves) == ["planner", "lowlevel"]  # the order they were trained in
  steps, loss = curves["planner"]["loss"]
  np.testing.assert_array_equal(steps, [50, 100, 150])
  np.testing.assert_array_equal(loss, [3.0, 1.5, 1.0])
  assert steps.dtype == np.int64 and loss.dtype == np.float64
  np.testing.assert_array_equal(curves["planner"]["hand/l1_pose"][0], [100])
  assert "note" not in curves["planner"]
  np.testing.assert_array_equal(curves["lowlevel"]["loss"][0], [50])  # the cut line is left out


@pytest.mark.parametrize("line, msg", [
    ("not json", "line 2: not JSON"),
    ("[1, 2]", "line 2: expected a JSON object, got list"),
    ('{"step": 100, "loss": 1.0}', "line 2, field 'stage': expected str, got None"),
    ('{"stage": "policy", "step": "100"}', "line 2, field 'step': expected int, got '100'"),
])
def test_bad_lines_name_the_file_line_and_field(tmp_path, line, msg):
  path = tmp_path / "metrics.jsonl"
  _write(path, [_rec("policy", 50, 1.0)], tail=line + "\n" + json.dumps(_rec("policy", 150, 1.0)))
  with pytest.raises(metrics_file.MetricsFileError, match=msg) as err:
    metrics_file.read_metrics(path)
  assert str(path) in str(err.value)


def test_a_folder_without_metrics_is_named(tmp_path):
  with pytest.raises(FileNotFoundError, match="no metrics.jsonl"):
    metrics_file.read_metrics(tmp_path)


def test_the_writer_cuts_a_killed_runs_half_line_before_appending(tmp_path):
  _write(tmp_path / "metrics.jsonl", [_rec("policy", 50, 2.0)], tail='{"stage": "pol')
  writer = loop._Writer(tmp_path, tensorboard=False)
  writer.write("policy", 100, {"loss": 1.0})
  writer.close()
  lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
  assert [json.loads(x)["step"] for x in lines] == [50, 100]


def test_training_curves_png(tmp_path):
  pytest.importorskip("matplotlib")
  cv2 = pytest.importorskip("cv2")
  from experiments import plot_training

  runs = []
  for name, keys in (("act", ["robot/l1_joints"]), ("egomimic", ["robot/l1_joints", "hand/l1_pose"])):
    run = tmp_path / name
    run.mkdir()
    _write(run / "metrics.jsonl", [_rec("policy", s, 10.0 / s, **{k: 1.0 / s for k in keys})
                                   for s in range(50, 501, 50)])
    runs.append(run)
  out = plot_training.plot(runs, tmp_path / "training.png", title="two runs")
  img = cv2.imread(str(out))
  assert img is not None and img.shape[0] > 300 and img.shape[1] > 800
  assert not list(tmp_path.glob("*.partial"))
  with pytest.raises(ValueError, match="--names has 1 entries for 2 runs"):
    plot_training.plot(runs, tmp_path / "x.png", names=["a"])
  with pytest.raises(ValueError, match=r"--stages \['planner'\]: no run logged them"):
    plot_training.plot(runs, tmp_path / "x.png", stages=["planner"])
