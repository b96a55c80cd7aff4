"""A collection folder keeps the settings its episodes were made with, and a config that asks for
other episodes is refused with the fields that differ (experiments/collection_settings.py)."""

import json

import pytest

from experiments import collection_settings as cs
from experiments.configs import bowl, laundry


def test_a_new_folder_gets_the_settings_and_the_same_config_passes(tmp_path):
  c = bowl.get_config("smoke")
  folder = tmp_path / "robot"
  cs.check(folder, c, "robot", write=True)
  recorded = json.loads((folder / cs.MANIFEST).read_text())
  assert recorded == cs.settings(c, "robot")
  assert recorded["seed"] == 0 and recorded["head_hw"] == [48, 64]
  assert recorded["env"]["scene_variant"] == "default"
  cs.check(folder, c, "robot")
  cs.check(folder, c, "robot", write=True)  # resuming: unchanged
  assert json.loads((folder / cs.MANIFEST).read_text()) == recorded


def test_how_an_episode_is_computed_is_not_a_setting():
  a, b = bowl.get_config("smoke"), bowl.get_config("smoke")
  b.collect.update(batch=7, chunk_steps=50, render_chunk=3, write_threads=1, compression=0)
  b.collect.hand.update(batch=5, chunk_s=1.0, render_chunk=4)
  for embodiment in ("robot", "hand"):
    assert cs.settings(a, embodiment) == cs.settings(b, embodiment)


def test_other_settings_are_refused_naming_the_file_and_every_field(tmp_path):
  c = bowl.get_config("smoke")
  cs.check(tmp_path / "aria", c, "hand", write=True)
  c.collect.hand.scene_variant = "new"  # the paper's new-scene test: recordings in another scene
  c.seed = 3
  with pytest.raises(ValueError) as e:
    cs.check(tmp_path / "aria", c, "hand")
  message = str(e.value)
  assert str(tmp_path / "aria" / cs.MANIFEST) in message
  assert "hand.scene_variant: recorded 'default', the config asks for 'new'" in message
  assert "seed: recorded 0, the config asks for 3" in message
  assert "delete this one" in message


def test_a_robot_folder_refuses_another_scene_or_image_size(tmp_path):
  c = bowl.get_config("smoke")
  cs.check(tmp_path, c, "robot", write=True)
  c.collect.head_hw = (96, 128)
  with pytest.raises(ValueError, match=r"head_hw: recorded \[48, 64\], the config asks for "
                                       r"\[96, 128\]"):
    cs.check(tmp_path, c, "robot", write=True)


def test_laundry_recordings_keep_their_shirt_palette(tmp_path):
  c = laundry.get_config("smoke")
  assert cs.settings(c, "hand")["shirt_colors"] == "train"
  cs.check(tmp_path, c, "hand", write=True)
  c.env.shirt_colors = "heldout"
  with pytest.raises(ValueError, match="shirt_colors: recorded 'train'"):
    cs.check(tmp_path, c, "hand")


def test_a_folder_collected_before_the_file_existed_gets_it_with_a_note(tmp_path, capsys):
  (tmp_path / "episode_000000.hdf5").write_bytes(b"")
  cs.check(tmp_path, bowl.get_config("smoke"), "robot")  # reading only: nothing to compare
  assert not (tmp_path / cs.MANIFEST).exists()
  cs.check(tmp_path, bowl.get_config("smoke"), "robot", write=True)
  assert "no collection.json" in capsys.readouterr().out
  assert (tmp_path / cs.MANIFEST).is_file()


def test_a_damaged_file_is_named(tmp_path):
  (tmp_path / cs.MANIFEST).write_text("{")
  with pytest.raises(ValueError, match=r"collection.json: not valid JSON"):
    cs.check(tmp_path, bowl.get_config("smoke"), "robot")
  with pytest.raises(ValueError, match="embodiment 'arm'"):
    cs.settings(bowl.get_config("smoke"), "arm")


def test_differences_name_fields_only_one_side_has():
  assert cs.differences({"a": {"b": 1}, "c": 2}, {"a": {"b": 1}, "d": None}) == [
      "c: recorded 2, the config asks for nothing", "d: recorded nothing, the config asks for None"]
