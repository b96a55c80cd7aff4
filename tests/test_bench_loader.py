"""bench/bench_loader.py on tiny robot and hand datasets: every row it reports is a rate, the
paired rows included (a robot and a hand source read side by side, in threads and processes)."""

import json
import pathlib
import sys

import pytest

import hand_recordings
import robot_collection as rc

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))


@pytest.mark.parametrize("overlay_on", ["host", "device"])
def test_the_bench_reads_a_robot_and_a_hand_dataset_side_by_side(tmp_path, overlay_on):
  import bench_loader  # noqa: PLC0415 (bench/ on the path above)

  robot = rc.built_dataset(tmp_path / "robot")
  hand_recordings.write_folder(tmp_path / "aria")
  out = tmp_path / "loader.json"
  assert bench_loader.main(["--dataset", str(robot), "--hand", str(tmp_path / "aria"),
                            "--batch", "4", "--steps", "2", "--warmup", "1", "--workers", "1",
                            "--processes", "1", "--overlay_hw", "", "--overlay_on", overlay_on,
                            "--out", str(out)]) == 0
  result = json.loads(out.read_text())
  rows = ["read_raw", "read", "prefetch_1_threads", "prefetch_1_processes", "device",
          "paired_threads", "paired_1_processes"]
  for row in rows:
    assert result[f"{row}_samples_per_s"] > 0, row
  assert result["hand_build_steps"] > 0 and result["hand_head_bytes_per_frame"] > 0
