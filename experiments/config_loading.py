"""`--config=bowl.py[:variant]` resolves bare file names in experiments/configs/.

ml_collections' config flags take a path; users type the config's name. `resolve_argv` rewrites
the flag before absl parses it, so `--config=bowl.py`, `--config=bowl.py:smoke` and an explicit
path all work, and `--config.some.field=value` overrides keep working.
"""

from __future__ import annotations

import os
import pathlib

CONFIG_DIR = pathlib.Path(__file__).resolve().parent / "configs"


def resolve(value: str) -> str:
  path, sep, variant = value.partition(":")
  if not os.path.exists(path) and (CONFIG_DIR / path).exists():
    path = str(CONFIG_DIR / path)
  if not os.path.exists(path):
    names = sorted(p.name for p in CONFIG_DIR.glob("*.py") if not p.name.startswith("_"))
    raise SystemExit(f"--config={value}: no such file; configs in {CONFIG_DIR}: {', '.join(names)}")
  return path + sep + variant


def resolve_argv(argv: list[str]) -> list[str]:
  out = []
  it = iter(range(len(argv)))
  for i in it:
    a = argv[i]
    if a.startswith("--config="):
      out.append("--config=" + resolve(a[len("--config="):]))
    elif a == "--config" and i + 1 < len(argv):
      out += ["--config", resolve(argv[i + 1])]
      next(it, None)
    else:
      out.append(a)
  return out


def load(value: str):
  """`bowl.py[:variant]` (or a path) -> the config its get_config returns, without absl flags."""
  import importlib.util  # noqa: PLC0415

  path, _, variant = resolve(value).partition(":")
  spec = importlib.util.spec_from_file_location("_loaded_config", path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module.get_config(variant or None)
