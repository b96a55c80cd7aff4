"""bench/bench_train.py's config overrides (`--set FIELD=VALUE`), without compiling a step."""

import importlib.util
import pathlib

import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "bench_train.py"


@pytest.fixture(scope="module")
def bench_train():
  spec = importlib.util.spec_from_file_location("bench_train", _PATH)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def test_overrides_reach_the_resolved_config(bench_train):
  c = bench_train.setting_config("smoke", "act", ["model.backbone_norm=frozen_bn",
                                                  "data.robot_batch=3", "model.backbone_widths=(8, 8)"])
  assert c.model.backbone_norm == "frozen_bn"
  assert c.data.robot_batch == 3 and tuple(c.model.backbone_widths) == (8, 8)
  paper = bench_train.setting_config("paper", "egomimic", ["model.dtype=float32"])
  assert tuple(paper.data.head_hw) == (480, 640) and paper.model.dtype == "float32"


@pytest.mark.parametrize("item, match", [("model.nope=1", "no field 'model.nope'"),
                                         ("nothing.at.all=1", "no field 'nothing.at.all'"),
                                         ("model.dtype", "expected FIELD=VALUE")])
def test_bad_overrides_name_the_field(bench_train, item, match):
  with pytest.raises(SystemExit, match=match):
    bench_train.setting_config("smoke", "act", [item])


def test_floors_come_from_the_card_tables(bench_train):
  class Card:
    device_kind = "NVIDIA H100 80GB HBM3"
  assert bench_train.peak_flops(Card()) == 989e12
  assert bench_train.peak_flops(Card(), bench_train.PEAK_HBM) == 3.35e12
  Card.device_kind = "cpu"
  assert bench_train.peak_flops(Card()) is None
