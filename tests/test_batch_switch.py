"""batch_switch.when: the values of a per-element select, with fn skipped when no element needs it."""

import re

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.sim import batch_switch


def _counted(calls):
  def fn(v):
    jax.debug.callback(lambda: calls.append(1))
    return dict(a=v * 2.0 + 1.0, b=jnp.stack([v, -v]).astype(jnp.int32))
  return fn


def _select(pred, v, default):
  out = dict(a=v * 2.0 + 1.0, b=jnp.stack([v, -v]).astype(jnp.int32))
  return jax.tree.map(lambda u, w: jnp.where(pred, u, w), out, default)


def test_unbatched_is_a_cond():
  calls = []
  fn = _counted(calls)
  default = dict(a=jnp.float32(-5.0), b=jnp.array([7, 7], jnp.int32))
  f = jax.jit(lambda p, v: batch_switch.when(p, fn, v, default))
  out = jax.block_until_ready(f(jnp.bool_(False), jnp.float32(3.0)))
  assert float(out["a"]) == -5.0 and out["b"].tolist() == [7, 7] and not calls
  out = jax.block_until_ready(f(jnp.bool_(True), jnp.float32(3.0)))
  assert float(out["a"]) == 7.0 and out["b"].tolist() == [3, -3] and calls


def test_vmapped_matches_the_select_and_skips_when_no_element_needs_it():
  calls = []
  fn = _counted(calls)
  v = jnp.arange(6, dtype=jnp.float32)
  default = dict(a=-jnp.ones(6), b=jnp.full((6, 2), 9, jnp.int32))
  f = jax.jit(jax.vmap(lambda p, v, d: batch_switch.when(p, fn, v, d)))
  ref = jax.vmap(_select)
  pred = jnp.array([False, True, False, False, True, False])
  out = jax.block_until_ready(f(pred, v, default))
  jax.tree.map(np.testing.assert_array_equal, out, ref(pred, v, default))
  assert calls  # some element needed fn: it ran for the batch
  calls.clear()
  none = jnp.zeros(6, bool)
  out = jax.block_until_ready(f(none, v, default))
  jax.tree.map(np.testing.assert_array_equal, out, default)
  assert not calls  # no element needed fn: it did not run


def test_default_none_is_zeros():
  out = jax.jit(lambda p: batch_switch.when(p, lambda v: (v * jnp.ones(3), jnp.int32(4)), 2.0))(False)
  np.testing.assert_array_equal(out[0], np.zeros(3))
  assert int(out[1]) == 0 and out[1].dtype == jnp.int32


def test_nested_vmap_and_unbatched_operands():
  calls = []
  fn = _counted(calls)
  v = jnp.arange(6, dtype=jnp.float32).reshape(2, 3)
  default = dict(a=jnp.float32(-1.0), b=jnp.array([9, 9], jnp.int32))  # the same for every element
  f = jax.jit(jax.vmap(jax.vmap(lambda p, v: batch_switch.when(p, fn, v, default))))
  pred = jnp.array([[False, False, False], [False, True, False]])
  out = jax.block_until_ready(f(pred, v))
  ref = jax.vmap(jax.vmap(lambda p, v: _select(p, v, default)))(pred, v)
  jax.tree.map(np.testing.assert_array_equal, out, ref)
  assert calls
  calls.clear()
  jax.block_until_ready(f(jnp.zeros((2, 3), bool), v))
  assert not calls


def _unconditional_computations(hlo: str) -> dict:
  """Optimized HLO text -> {computation name: its text} of every computation the entry reaches
  without entering a conditional's branch: what runs on every call, whatever the predicates."""
  comps = {}
  for block in re.split(r"\n(?=\S)", hlo):
    m = re.match(r"(?:ENTRY )?(%[\w.\-]+)", block)
    if m:
      comps[m.group(1)] = block
  entry = next(name for name, block in comps.items() if block.startswith("ENTRY"))
  seen, todo = set(), [entry]
  while todo:
    name = todo.pop()
    if name in seen:
      continue
    seen.add(name)
    for line in comps[name].split("\n")[1:]:
      if " conditional(" in line:
        continue  # its branches run only when taken
      todo += [c for c in re.findall(r"%[\w.\-]+", line.split("=", 1)[-1]) if c in comps]
  return {name: comps[name] for name in seen}


def test_the_skipped_work_is_not_hoisted_out():
  """A heavy fn that does not depend on the predicate: after XLA's optimizations its loop and its
  matmul are still only inside a conditional's branch, none of them on the path every call runs
  (XLA hoists predicate-independent work out of loops; the packing keeps it in the branch)."""
  def heavy(m):
    return jax.lax.fori_loop(0, 200, lambda i, a: jnp.tanh(a @ m), m)

  m = jnp.broadcast_to(jnp.eye(64) * 0.5, (4, 64, 64))
  f = jax.jit(jax.vmap(lambda p, m: batch_switch.when(p, heavy, m, m)))
  hlo = f.lower(jnp.zeros(4, bool), m).compile().as_text()
  assert " dot(" in hlo and " tanh(" in hlo  # the work is in the program...
  always = _unconditional_computations(hlo)
  assert not [n for n, block in always.items() if " dot(" in block or " tanh(" in block]
  # ...and a plain vmapped cond (a select of both branches) runs it on every call: the check bites
  g = jax.jit(jax.vmap(lambda p, m: jax.lax.cond(p, heavy, lambda m: m, m)))
  plain = _unconditional_computations(g.lower(jnp.zeros(4, bool), m).compile().as_text())
  assert [n for n, block in plain.items() if " dot(" in block]


def test_elements_needing_fn_are_packed_in_passes_of_a_fraction_of_the_batch():
  """20 elements: passes of ceil(20 / PACK_DIVISOR); any number of them needing fn, in any places,
  gets the select's values (the passes gather them and scatter the results back)."""
  f = jax.jit(jax.vmap(lambda p, v, d: batch_switch.when(p, _counted([]), v, d)))
  v = jnp.arange(20, dtype=jnp.float32) - 7.0
  default = dict(a=jnp.full(20, -3.0), b=jnp.full((20, 2), 5, jnp.int32))
  rng = np.random.default_rng(0)
  for pred in (np.ones(20, bool), np.eye(20, dtype=bool)[19], rng.random(20) < 0.45,
               rng.random(20) < 0.1):
    pred = jnp.asarray(pred)
    out = f(pred, v, default)
    jax.tree.map(np.testing.assert_array_equal, out, jax.vmap(_select)(pred, v, default))


def test_key_arrays_pass_through():
  keys = jax.random.split(jax.random.key(0), 5)
  pred = jnp.array([True, False, False, True, False])
  out = jax.jit(jax.vmap(lambda p, k: batch_switch.when(p, lambda k: jax.random.split(k)[0], k, k)))(
      pred, keys)
  want = jnp.where(pred, jax.random.key_data(jax.vmap(lambda k: jax.random.split(k)[0])(keys)).T,
                   jax.random.key_data(keys).T).T
  np.testing.assert_array_equal(jax.random.key_data(out), want)


_SHARDED = """
import re, jax, jax.numpy as jnp
from jax.sharding import AxisType, NamedSharding, PartitionSpec as P
from egomimic_jax.sim import batch_switch
from egomimic_jax.train import sharding
fn = lambda v: dict(a=jnp.tanh(v["x"] @ v["m"]), b=v["x"].sum())
for mesh in (sharding.make_mesh(), jax.make_mesh((8,), ("data",), axis_types=(AxisType.Explicit,))):
  sh = NamedSharding(mesh, P("data"))
  ops = dict(x=jnp.linspace(0, 1, 128 * 16).reshape(128, 16), m=jnp.ones((128, 16, 16)) / 16)
  pred = jnp.arange(128) % 7 == 0
  ops, pred = jax.device_put((ops, pred), sh)
  default = jax.tree.map(jnp.zeros_like, jax.vmap(fn)(ops))
  f = jax.jit(jax.vmap(lambda p, o, d: batch_switch.when(p, fn, o, d)), out_shardings=sh)
  hlo = f.lower(pred, ops, default).compile().as_text()
  out = f(pred, ops, default)
  ref = jax.vmap(lambda p, o, d: jax.tree.map(lambda a, b: jnp.where(p, a, b), fn(o), d))(
      pred, ops, default)
  assert all(bool(jnp.array_equal(a, b)) for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref)))
  print("gathers", len(re.findall(r"\\ball-gather(-start)?\\(", hlo))
        + len(re.findall(r"\\ball-to-all\\(", hlo)))
"""


def test_a_batch_sharded_over_devices_is_packed_on_each_device():
  """8 fake CPU devices, the batch on them: the values are the select's and the packing moves no
  environment between devices (no all-gather or all-to-all in the compiled program)."""
  import fake_devices

  r = fake_devices.run(_SHARDED, devices=8, timeout=300)
  assert r.returncode == 0, r.stderr[-3000:]
  assert r.stdout.split() == ["gathers", "0", "gathers", "0"], r.stdout
