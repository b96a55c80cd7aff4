"""Collection on several devices: a batch's episodes split over the mesh's data axis, robot and
human, with the episodes one device collects. The two-device run is a fresh interpreter with two
fake CPU devices (the device count is fixed when JAX starts); slow: it compiles both collectors
twice. Batch rounding to the device count is checked here without compiling anything."""

import fake_devices
import pytest

from experiments import collect

CODE = r"""
import pathlib, sys, tempfile
import h5py, jax, numpy as np
from experiments import human_recorder
from experiments.collect import RobotCollector
from experiments.configs import bowl
from egomimic_jax.eval import conditions as cond_lib
from egomimic_jax.train import sharding
assert jax.device_count() == 2, jax.devices()
one = sharding.make_mesh(jax.devices()[:1])
root = pathlib.Path(tempfile.mkdtemp())

cfg = bowl.get_config("smoke")
cfg.env.episode_s = 0.4  # 20 control steps
cfg.collect.update(chunk_steps=10, batch=2, head_hw=(12, 16), wrist_hw=(8, 10))
two_dev, one_dev = RobotCollector(cfg), RobotCollector(cfg, mesh=one)
assert two_dev.devices == 2 and one_dev.devices == 1
s, _ = two_dev._init(*cond_lib.collection_keys(3, [0, 7]))
assert len(s.data.qpos.sharding.device_set) == 2, s.data.qpos.sharding
for name in ("r2", "r1", "h2", "h1"):
  (root / name).mkdir()
points = [c.collect([0, 7], root / name, seed=3) for c, name in ((two_dev, "r2"), (one_dev, "r1"))]
assert points[0] == points[1], points
for name in ("episode_000000.hdf5", "episode_000007.hdf5"):
  with h5py.File(root / "r2" / name) as a, h5py.File(root / "r1" / name) as b:
    for k in ("observations/qpos", "observations/qvel", "action"):
      np.testing.assert_allclose(a[k][:], b[k][:], atol=1e-5, err_msg=f"{name} {k}")
    for k in ("cam_high", "cam_left_wrist", "cam_right_wrist"):
      u, v = a["observations/images/" + k][:], b["observations/images/" + k][:]
      assert u.shape == v.shape and (u == v).mean() > 0.999, (name, k, (u == v).mean())
    np.testing.assert_array_equal(a["observations/timestamp_ns"][:], b["observations/timestamp_ns"][:])

cfg.collect.hand.update(batch=2, episode_s=0.5, chunk_s=0.25, rgb_size=24, dropout_rate=0.0,
                        tracking_noise=0.0)
two_dev, one_dev = human_recorder.HumanCollector(cfg), human_recorder.HumanCollector(cfg, mesh=one)
carry = two_dev._init(jax.numpy.stack([jax.random.key(0), jax.random.key(1)]))
assert len(carry[0].data.qpos.sharding.device_set) == 2, carry[0].data.qpos.sharding
tracks, points = {}, {}
for c, name in ((two_dev, "h2"), (one_dev, "h1")):
  tracks[name] = []
  points[name] = c.collect([0, 1], root / name, seed=0, tracks_out=tracks[name])
assert points["h2"] == points["h1"], points
# Float-order noise of the batch split (1e-8 m after a step) grows through the hands' contacts:
# 7e-4 seen on a wrist rotation after 25 control steps; episodes swapped or mis-seeded would
# differ by centimeters.
for a, b in zip(tracks["h2"], tracks["h1"]):
  np.testing.assert_allclose(a["frame_step"], b["frame_step"])
  for k in ("T_world_rgb", "landmarks", "T_world_wrist"):
    np.testing.assert_allclose(a[k][:2], b[k][:2], atol=1e-5, err_msg=k)  # the first frames
    np.testing.assert_allclose(a[k], b[k], atol=5e-3, err_msg=k)
files = lambda d: sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())
assert files(root / "h2") == files(root / "h1")
print("ok")
"""


@pytest.mark.slow
def test_two_devices_collect_what_one_device_collects():
  out = fake_devices.run(CODE, devices=2, timeout=1500)
  assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-4000:]


class _Collector:
  """Records the compiled batches it is asked for; no simulation."""
  devices = 4

  def __init__(self):
    self.batches = []

  def collect(self, ids, out, seed, n_real, bar):
    self.batches.append((list(ids), n_real))
    bar.update(n_real)
    return [1] * n_real


def test_a_batch_is_rounded_up_to_a_multiple_of_the_devices(tmp_path, capsys):
  c = _Collector()
  collect.run_batches(c, [0, 1, 2, 3, 4, 5, 6], tmp_path, seed=0, batch=3, what="episodes")
  assert [len(ids) for ids, _ in c.batches] == [4, 4]  # 3 -> 4 over 4 devices, the last padded
  assert [ids[:n] for ids, n in c.batches] == [[0, 1, 2, 3], [4, 5, 6]]
  assert "batch 3 -> 4" in capsys.readouterr().out
