"""Write-then-rename, so that a final file name only ever holds a complete file.

A reader that finds `closed_loop_trajectory.csv`, `summary.json` or `config.json` can trust it:
writers build the file under a hidden temporary name in the same directory and `os.replace` it into
place (atomic on POSIX) only after the content was written and flushed. A failed write leaves
nothing under the final name. The renamed file gets the permissions a plain `open(path, "w")`
would have given it (0o666 less the process's umask), not the 0o600 of a temporary file.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import tempfile
from typing import Any, Callable, Iterator


def _umask() -> int:
  mask = os.umask(0o022)  # read once, at import: os.umask only reads by setting
  os.umask(mask)
  return mask


_FILE_MODE = 0o666 & ~_umask()


def temporary_sibling(final_path: str | os.PathLike) -> pathlib.Path:
  """Creates an empty hidden file beside `final_path` and returns its path.

  The name keeps the final suffix (`.x.partial.mp4`) because some writers (OpenCV's VideoWriter)
  pick the container from it.
  """
  final_path = pathlib.Path(final_path)
  final_path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=final_path.parent, prefix=f".{final_path.name}.",
                             suffix=f".partial{final_path.suffix}")
  os.close(fd)
  return pathlib.Path(tmp)


@contextlib.contextmanager
def atomic_path(final_path: str | os.PathLike) -> Iterator[pathlib.Path]:
  """Yields a temporary path beside `final_path`; renames it into place when the block succeeds.

  On an exception the temporary file is removed and nothing appears under `final_path`.
  """
  tmp = temporary_sibling(final_path)
  try:
    yield tmp
    os.chmod(tmp, _FILE_MODE)
    os.replace(tmp, final_path)
  finally:
    if tmp.exists():
      tmp.unlink()


def write_text_atomic(final_path: str | os.PathLike, text: str) -> pathlib.Path:
  """Writes `text` (UTF-8, '\\n' line ends) to `final_path` through `atomic_path`."""
  with atomic_path(final_path) as tmp:
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
      f.write(text)
      f.flush()
      os.fsync(f.fileno())
  return pathlib.Path(final_path)


def write_json_atomic(final_path: str | os.PathLike, obj: Any, indent: int | None = 1,
                      default: Callable[[Any], Any] | None = None) -> pathlib.Path:
  """`json.dumps(obj)` written through `write_text_atomic` (a trailing newline added)."""
  return write_text_atomic(final_path, json.dumps(obj, indent=indent, default=default) + "\n")
