"""bench/boxed_variants.py: each variant in its own process and time box, run some at once, the
rows in the names' order whatever order they end in, a variant past its box reported as such."""

import json
import pathlib
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import boxed_variants  # noqa: E402

CHILD = '''
import json, sys, time
name = sys.argv[-1].split("=", 1)[1]
if name == "slow":
  time.sleep(30)
if name == "broken":
  sys.exit("it broke")
time.sleep(float(sys.argv[1]))
print("noise")
print("RESULT " + json.dumps(dict(variant=name, value=len(name))))
'''


@pytest.fixture(scope="module")
def child(tmp_path_factory):
  path = tmp_path_factory.mktemp("boxed") / "child.py"
  path.write_text(CHILD)
  return path


def test_rows_in_order_the_late_and_the_broken_reported(child, tmp_path):
  out = tmp_path / "rows.json"
  shown = []
  t0 = time.perf_counter()
  rows = boxed_variants.run(child, ("a", "slow", "broken", "bbb"), ["0.5"], timeout=5,
                            meta=dict(card="none"), out=str(out), parallel=4, show=shown.append)
  wall = time.perf_counter() - t0
  assert [r["variant"] for r in rows] == ["a", "slow", "broken", "bbb"]
  assert rows[0]["value"] == 1 and rows[3]["value"] == 3
  assert rows[1]["error"] == "not done in its 5 s box"
  assert "it broke" in rows[2]["error"] and rows[2]["error"].startswith("exit 1")
  assert all(r["process_s"] > 0 for r in rows)
  assert wall < 15, wall  # four at once: the 5 s box once, not once per variant
  saved = json.loads(out.read_text())
  assert saved["meta"] == dict(card="none", parallel=4) and saved["rows"] == rows
  assert len(shown) == 4 and shown[-1]["variant"] == "slow"  # shown as each ends


def test_dump_sets_the_xla_flags_of_the_named_variant_only(tmp_path):
  child = tmp_path / "flags.py"
  child.write_text("import json, os, sys\nname = sys.argv[-1].split('=', 1)[1]\n"
                   "print('RESULT ' + json.dumps(dict(variant=name, "
                   "flags=os.environ.get('XLA_FLAGS', ''))))\n")
  rows = boxed_variants.run(child, ("x", "y"), [], timeout=30, meta={}, dump=("y",),
                            dump_dir=str(tmp_path / "dump"), module_re="prog.*")
  assert "--xla_dump_to" not in rows[0]["flags"]
  assert f"--xla_dump_to={tmp_path / 'dump' / 'y'}" in rows[1]["flags"]
  assert "--xla_dump_hlo_module_re=prog.*" in rows[1]["flags"]
