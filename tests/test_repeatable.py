"""Repeatable programs: the compile options reach XLA, and every program of both collectors gets
them (or not) as collect.deterministic says."""

import jax
import jax.numpy as jnp
import pytest

from egomimic_jax import repeatable
from experiments import collect, collection_settings, human_recorder
from experiments.configs import bowl


def test_the_options_reach_the_compiler(monkeypatch):
  f = lambda x: (x * 2.0).sum()
  assert float(repeatable.jit(f, True)(jnp.ones(3))) == 6.0  # a known option: compiles on the CPU
  assert repeatable.compiler_options(False) is None
  monkeypatch.setattr(repeatable, "OPTIONS", {"xla_no_such_option_here": True})
  with pytest.raises(Exception, match="xla_no_such_option_here"):
    repeatable.jit(lambda x: (x * 3.0).sum(), True)(jnp.ones(3))
  assert float(repeatable.jit(lambda x: (x * 4.0).sum(), False)(jnp.ones(3))) == 12.0


@pytest.fixture
def jit_calls(monkeypatch):
  """The `deterministic` argument of every repeatable.jit call made while the test runs."""
  calls = []

  def recording_jit(fun, det, **kwargs):
    calls.append(det)
    return jax.jit(fun, compiler_options=repeatable.compiler_options(det), **kwargs)

  monkeypatch.setattr(repeatable, "jit", recording_jit)
  return calls


@pytest.mark.parametrize("deterministic", [True, False, None])
def test_every_collection_program_is_compiled_as_the_config_says(jit_calls, deterministic):
  cfg = bowl.get_config("smoke")
  if deterministic is None:  # a config from before the field: deterministic
    del cfg.collect["deterministic"]
  else:
    cfg.collect.deterministic = deterministic
  want = deterministic is not False
  assert collection_settings.deterministic(cfg) is want
  collect.RobotCollector(cfg)
  human_recorder.HumanCollector(cfg)
  assert jit_calls == [want] * 6  # init, simulation and cameras of each


def test_the_setting_is_not_part_of_what_a_folder_holds(tmp_path):
  cfg = bowl.get_config("smoke")
  collection_settings.check(tmp_path, cfg, "robot", write=True)
  cfg.collect.deterministic = False  # a folder collected with it resumes without it
  collection_settings.check(tmp_path, cfg, "robot")
  assert "deterministic" not in (tmp_path / collection_settings.MANIFEST).read_text()


@pytest.mark.parametrize("deterministic", [True, False])
def test_every_evaluation_program_is_compiled_as_its_config_says(jit_calls, deterministic):
  from egomimic_jax.eval import policies, rollout  # noqa: PLC0415
  from egomimic_jax.sim import env as env_lib  # noqa: PLC0415

  rollout.reset_fn.cache_clear()
  rcfg = rollout.RolloutConfig(deterministic=deterministic, programs="fused")
  env = env_lib.make(env_lib.EnvConfig(episode_s=2.0))
  rollout.Program(env, policies.PolicySpec(kind="replay", chunk=10), rcfg)
  rollout.reset_fn.cache_clear()  # its programs were made with the recording jit
  assert jit_calls == [deterministic] * 6  # reset, init, infer, advance, fused, metrics
