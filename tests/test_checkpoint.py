"""Checkpoints: a killed run resumes to the same result, SIGTERM saves the step just taken, NaN
stops with the last good checkpoint intact, a mismatched checkpoint names its leaf, and a
checkpoint alone rebuilds the policy."""

import os
import signal

import jax
import numpy as np
import pytest

import train_setup
from egomimic_jax.data import batch_source
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import checkpoint, loop, methods, metrics_file

METHOD = "egomimic_no_human"  # the step test_train_step compiles too: one compilation for both


class _Killed(Exception):
  pass


class _Wrapped:
  """A robot source that dies at `kill_at` (a killed job), sends this process SIGTERM at
  `term_at` (a stopped one) or returns NaN proprio from `nan_at`."""
  embodiment = ROBOT

  def __init__(self, real, kill_at=None, nan_at=None, term_at=None):
    self.real, self.kill_at, self.nan_at, self.term_at = real, kill_at, nan_at, term_at

  def get(self, step):
    if step == self.kill_at:
      raise _Killed(step)
    if step == self.term_at:
      os.kill(os.getpid(), signal.SIGTERM)
    b = self.real.get(step)
    if self.nan_at is not None and step >= self.nan_at:
      b["proprio"] = np.full_like(b["proprio"], np.nan)
    return b

  def __getattr__(self, name):
    return getattr(self.real, name)


def _sources(c, **kw):
  c = methods.resolve(c)
  d = c.data
  src = {e: batch_source.SyntheticSource(e, b, d.head_hw, d.wrist_hw, d.chunk, c.seed)
         for e, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch))}
  src[ROBOT] = _Wrapped(src[ROBOT], **kw)
  return src


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
  d = tmp_path_factory.mktemp("straight")
  c = train_setup.config(METHOD, steps=4)
  return d, loop.train(c, d, sources=_sources(c))["stages"][0]["state"]


def test_resume_2_plus_2_equals_4(straight, tmp_path):
  _, four = straight
  c = train_setup.config(METHOD, steps=4)
  with pytest.raises(_Killed):
    loop.train(c, tmp_path, sources=_sources(c, kill_at=2))
  assert checkpoint.Checkpointer(tmp_path / "checkpoints" / "policy").all_steps() == [2]
  out = loop.train(c, tmp_path, sources=_sources(c))["stages"][0]
  assert out["resumed_from"] == 2
  assert int(out["state"].step) == 4
  steps, loss = metrics_file.read_metrics(tmp_path)["policy"]["loss"]
  np.testing.assert_array_equal(steps, [2, 4])  # the killed run's log and the resumed one's
  assert np.isfinite(loss).all()
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7),
               jax.device_get(out["state"].params), jax.device_get(four.params))
  # Once more, already finished: no step runs, and the summary keeps the logged final loss.
  again = loop.train(c, tmp_path, sources=_sources(c))["stages"][0]
  assert again["resumed_from"] == 4 and again["final"]["loss"] == pytest.approx(loss[-1])
  assert f"| {loss[-1]:.4f} |" in (tmp_path / "summary.md").read_text()


def test_sigterm_saves_the_step_just_taken_and_the_run_resumes_from_it(straight, tmp_path):
  """Stopped while fetching step 0's batch: step 0 runs, its state (step 1, between the
  checkpoints every 2 steps) is saved, the process would exit with 128 + SIGTERM; 1 + 3 steps
  equal 4, and the handlers are this process's own again."""
  _, four = straight
  c = train_setup.config(METHOD, steps=4)
  before = signal.getsignal(signal.SIGTERM)
  with pytest.raises(SystemExit) as stopped:
    loop.train(c, tmp_path, sources=_sources(c, term_at=0))
  assert stopped.value.code == 128 + signal.SIGTERM
  assert signal.getsignal(signal.SIGTERM) is before
  assert checkpoint.Checkpointer(tmp_path / "checkpoints" / "policy").all_steps() == [1]
  out = loop.train(c, tmp_path, sources=_sources(c))["stages"][0]
  assert out["resumed_from"] == 1 and int(out["state"].step) == 4
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7),
               jax.device_get(out["state"].params), jax.device_get(four.params))


def test_sources_train_makes_are_closed_also_when_it_dies(tmp_path, monkeypatch):
  """A loader's worker processes and shared memory end with the training that made them."""
  c = train_setup.config(METHOD, steps=4)
  closed = []

  class Closing:
    def __init__(self, real, emb):
      self.real, self.emb = real, emb

    def close(self):
      closed.append(self.emb)

    def __getattr__(self, name):
      return getattr(self.real, name)

  made = {e: Closing(s, e) for e, s in _sources(c, kill_at=2).items()}
  monkeypatch.setattr(loop, "make_sources", lambda config, mesh: made)
  with pytest.raises(_Killed):
    loop.train(c, tmp_path)
  assert sorted(closed) == sorted(made)
  closed.clear()
  given = {e: Closing(s, e) for e, s in _sources(c).items()}
  loop.train(c, tmp_path / "given", sources=given)  # sources given are the caller's to close
  assert closed == []


def test_nonfinite_loss_stops_with_the_step_and_keeps_the_last_good_checkpoint(tmp_path):
  c = train_setup.config(METHOD, steps=4)
  with pytest.raises(loop.NonFiniteLossError, match="at step 3"):
    loop.train(c, tmp_path, sources=_sources(c, nan_at=3))
  ckpt = checkpoint.Checkpointer(tmp_path / "checkpoints" / "policy")
  assert ckpt.all_steps() == [2]
  _, variables, meta = checkpoint.load_policy(tmp_path / "checkpoints" / "policy")
  assert meta["step"] == 2
  assert all(np.isfinite(x).all() for x in jax.tree.leaves(variables))


def test_checkpoint_alone_rebuilds_the_policy(straight):
  d, four = straight
  module, variables, meta = checkpoint.load_policy(d / "checkpoints" / "policy")
  assert meta["config"]["method"] == METHOD and meta["stage"] == "policy"
  assert set(meta["norm_stats"]) == {"robot"} and meta["data_fingerprints"]["robot"]
  assert module.config == methods.act_config(methods.resolve(train_setup.config(METHOD)))
  jax.tree.map(np.testing.assert_array_equal, jax.device_get(variables["params"]),
               jax.device_get(four.params))


def test_mismatched_checkpoint_names_the_leaf(straight):
  d, _ = straight
  c = train_setup.config(METHOD)
  c.model.latent = 4  # the smoke model has 8
  c = methods.resolve(c)
  stage = methods.stages(c)[0]
  prog = methods.program(c, stage)
  specs = {e: s.spec() for e, s in _sources(c).items()}
  abstract = jax.eval_shape(methods.make_init_fn(prog, specs), jax.random.key(0))
  with pytest.raises(checkpoint.CheckpointMismatchError) as err:
    checkpoint.Checkpointer(d / "checkpoints" / "policy").restore(abstract)
  msg = str(err.value)
  assert "leaf 'params/latent_out_proj/kernel' expected shape (4, 32)" in msg
  assert "found shape (8, 32)" in msg
