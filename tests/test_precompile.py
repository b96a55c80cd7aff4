"""A train step compiled ahead (precompile.train_steps) is the one training later loads from the
persistent compilation cache: the same program for the same config, on the loader's batches."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

import robot_collection as rc

ROOT = pathlib.Path(__file__).resolve().parents[1]
HIT = "Persistent compilation cache hit for 'jit_train_step'"
INIT_HIT = "Persistent compilation cache hit for 'jit_init_fn'"

_SCRIPT = """
import json, logging, sys
sys.path.insert(0, {tests!r})
import ml_collections
import train_setup
from egomimic_jax.train import loop, methods, precompile
c = train_setup.config("act", steps=2)
c.data.update(json.loads({data!r}))
c = methods.resolve(c)
if sys.argv[1] == "precompile":
  print(json.dumps(precompile.train_steps(c)))
else:
  logging.basicConfig(level=logging.WARNING)
  logging.getLogger("jax._src.compiler").setLevel(logging.DEBUG)
  loop.train(c, sys.argv[2])
"""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
  root = tmp_path_factory.mktemp("precompile")
  return rc.built_dataset(root)


def test_training_loads_the_step_compiled_ahead_from_the_cache(dataset, tmp_path):
  data = json.dumps(dict(source="tfds", robot_dataset=str(dataset), head_hw=list(rc.HEAD_HW),
                         wrist_hw=list(rc.WRIST_HW)))
  code = _SCRIPT.format(tests=str(ROOT / "tests"), data=data)
  env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"),
             JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
             PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
  run = lambda *args: subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, env=env,
                                     capture_output=True, text=True, timeout=900)
  ahead = run("precompile")
  assert ahead.returncode == 0, ahead.stderr[-3000:]
  assert list(json.loads(ahead.stdout.strip().splitlines()[-1])) == ["policy"]
  trained = run("train", str(tmp_path / "run"))
  assert trained.returncode == 0, trained.stderr[-3000:]
  assert HIT in trained.stderr, trained.stderr[-3000:]
  assert INIT_HIT in trained.stderr, trained.stderr[-3000:]  # the new run's initialization
