"""The :quick variants: the sim default's model on a quarter of its pixels, its own simulated data,
and a policy that builds at those sizes (shapes only: nothing is compiled)."""

import jax
import numpy as np
import pytest

from egomimic_jax.data import schema
from egomimic_jax.models import act as act_lib
from egomimic_jax.train import methods
from experiments.configs import bowl, groceries, laundry


@pytest.mark.parametrize("module", [bowl, laundry, groceries], ids=lambda m: m.__name__)
def test_quick_variant_keeps_the_model_and_shrinks_data_and_images(module):
  full, quick = module.get_config(), module.get_config("quick")
  assert quick.task == full.task and quick.env.episode_s == full.env.episode_s
  assert quick.model.to_dict() == full.model.to_dict()  # the paper's architecture
  assert np.prod(quick.data.head_hw) * 4 == np.prod(full.data.head_hw)
  assert np.prod(quick.data.wrist_hw) * 4 == np.prod(full.data.wrist_hw)
  assert tuple(quick.collect.head_hw) == tuple(quick.data.head_hw)  # collected as trained
  assert quick.data.source == "sim" and quick.data.sim.root == "data/quick_sim"
  assert quick.data.sim.robot_episodes == quick.data.sim.hand_episodes == 64
  assert quick.train.steps == 3000 and quick.data.robot_batch == quick.data.hand_batch == 32
  with pytest.raises(ValueError, match="'quick'"):
    module.get_config("huge")


def test_quick_policy_builds_at_its_image_sizes():
  c = methods.resolve(bowl.get_config("quick"))
  cfg = methods.act_config(c)
  d = c.data
  batches = {e: schema.batch_spec(e, 2, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk)
             for e in cfg.embodiments}
  variables = jax.eval_shape(lambda k, b: act_lib.init_variables(act_lib.ACTPolicy(cfg), k, b),
                             jax.random.key(0), batches)
  n = sum(np.prod(x.shape) for x in jax.tree.leaves(variables))
  assert 5e7 < n < 2e8, n  # the sim default's tens of millions of parameters
  out = jax.eval_shape(lambda v, b: act_lib.ACTPolicy(cfg).apply(v, b, schema.ROBOT), variables,
                       batches[schema.ROBOT])
  assert out["joints"].shape == (2, d.chunk, schema.JOINT_DIM)
