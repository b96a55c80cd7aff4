"""The rollout program on two (fake CPU) devices: episodes split over the mesh's data axis, padded
to a multiple of the device count, with the results of one device. Slow: two compilations of the
replay program in a subprocess (the device count is fixed when JAX starts)."""

import fake_devices
import pytest

CODE = r"""
import jax, numpy as np
from egomimic_jax.eval import conditions, replay, rollout
from egomimic_jax.sim import env as env_lib
from egomimic_jax.train import sharding
assert jax.device_count() == 2, jax.devices()
cfg = env_lib.EnvConfig(episode_s=1.0)
conds = conditions.make(3)  # 3 episodes: padded to 4 on two devices
rcfg = rollout.RolloutConfig(render_chunk=1)  # cameras rendered one env per device at a time
pol = replay.expert_policy(3, cfg.episode_steps)
two, info = rollout.evaluate(cfg, [pol], conds, rcfg)
assert info["groups"][0]["devices"] == 2 and info["groups"][0]["envs_per_dispatch"] == 4, info
prog = rollout.program(env_lib.make(cfg), pol.spec, rcfg, None)
ep = np.arange(4, dtype=np.int32) % 3
c = conds.take(ep)
carry = prog.init(jax.tree.map(lambda x: x[None], pol.params), prog.reset(c.keys, c.layouts), ep,
                  c.keys)
spec = carry.state.t.sharding.spec
assert tuple(spec) == (None, "data"), spec
one, _ = rollout.evaluate(cfg, [pol], conds, rcfg, mesh=sharding.make_mesh(jax.devices()[:1]))
np.testing.assert_allclose(two[0].actions, one[0].actions, atol=1e-4)
np.testing.assert_allclose(two[0].qpos, one[0].qpos, atol=1e-3)
print("ok")
"""


@pytest.mark.slow
def test_rollout_shards_episodes_over_two_devices():
  out = fake_devices.run(CODE, devices=2)
  assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-3000:]
