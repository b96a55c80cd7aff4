"""Column-wise CSV reading and writing for MPS files (csv + numpy, no pandas).

MPS CSVs are plain: one header line of column names, then one row per sample, comma separated, no
quoting. Readers select columns by name (the order inside the file is not relied on, and extra
columns such as the ECEF pose of a `*_geo_available` trajectory are ignored).
"""

from __future__ import annotations

import csv
import difflib
import os
import pathlib
from typing import Sequence

import numpy as np

from egomimic_jax.atomic_file import write_text_atomic
from data_pipelines.aria.errors import RecordingError


def read_columns(path: str | os.PathLike, required: Sequence[str], optional: Sequence[str] = (),
                 ints: Sequence[str] = (), strings: Sequence[str] = ()) -> dict[str, np.ndarray]:
  """Reads the named columns of a CSV file.

  Args:
    path: the CSV file.
    required: columns that must be in the header.
    optional: columns read when present (absent ones are left out of the result).
    ints: columns parsed as int64 (timestamps); `strings` are kept as str arrays; all others float64.

  Returns:
    {column name: (N,) array} for the required columns and the optional columns present.

  Raises:
    RecordingError: missing or empty file, missing column, a row with the wrong number of fields,
      no data rows, or a value that does not parse.
  """
  path = pathlib.Path(path)
  if not path.is_file():
    raise RecordingError(path, "file", "an existing CSV file")
  rows = [r for r in _rows(path) if r]
  if not rows:
    raise RecordingError(path, "header", f"a CSV header line with columns {list(required)}",
                         "an empty file")
  header = [h.strip() for h in rows[0]]
  body = rows[1:]
  index = {name: i for i, name in enumerate(header)}
  unknown = [h for h in header if h not in set(required) | set(optional)]
  for name in required:
    if name not in index:
      close = difflib.get_close_matches(name, unknown, n=1)
      hint = f"no such column (unexpected column '{close[0]}')" if close else "no such column"
      raise RecordingError(path, f"column '{name}'", "a column of that name in the header", hint)
  if not body:
    raise RecordingError(path, "rows", "at least one data row after the header", "none")
  bad = next((k for k, r in enumerate(body) if len(r) != len(header)), None)
  if bad is not None:
    raise RecordingError(path, f"line {bad + 2}", f"{len(header)} fields as in the header",
                         f"{len(body[bad])}")
  columns = list(zip(*body))
  out = {}
  for name in list(required) + [n for n in optional if n in index]:
    out[name] = _parse(path, name, columns[index[name]], ints, strings)
  return out


def read_header(path: str | os.PathLike) -> list[str]:
  """Column names of a CSV file's first line (to tell format versions apart before reading)."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise RecordingError(path, "file", "an existing CSV file")
  first = next(iter(_rows(path, first_only=True)), [])
  return [h.strip() for h in first]


def _rows(path: pathlib.Path, first_only: bool = False) -> list[list[str]]:
  """The file's CSV rows (only the first with first_only); bytes that are not UTF-8 are an error."""
  try:
    with open(path, newline="", encoding="utf-8") as f:
      reader = csv.reader(f)
      return [next(reader, [])] if first_only else list(reader)
  except UnicodeDecodeError as e:
    raise RecordingError(path, "file", "UTF-8 text",
                         f"byte {e.object[e.start:e.start + 1]!r} at offset {e.start}") from None


def _parse(path, name, values, ints, strings) -> np.ndarray:
  if name in strings:
    return np.asarray(values, dtype=str)
  dtype, what = (np.int64, "an integer") if name in ints else (np.float64, "a number")
  try:
    return np.asarray(values, dtype=dtype)
  except (ValueError, OverflowError):
    for k, v in enumerate(values):
      try:
        dtype(v)
      except (ValueError, OverflowError):
        raise RecordingError(path, f"column '{name}' line {k + 2}", what, repr(v)) from None
    raise


def check_strictly_increasing(path, name: str, values: np.ndarray) -> None:
  """Raises RecordingError naming the first line whose `name` value is not above the previous one."""
  steps = np.diff(values)
  bad = np.flatnonzero(steps <= 0)
  if bad.size:
    k = int(bad[0]) + 1
    raise RecordingError(path, f"column '{name}' line {k + 2}",
                         "strictly increasing timestamps",
                         f"{values[k]} after {values[k - 1]}")


def write_columns(path: str | os.PathLike,
                  columns: Sequence[tuple[str, np.ndarray, str]]) -> pathlib.Path:
  """Writes (name, (N,) values, printf format) columns as a CSV, atomically (see atomic_file).

  String columns use the format "%s". Lines end with '\\n', as MPS writes them.
  """
  if not columns:
    raise ValueError("no columns to write")
  n = len(columns[0][1])
  cells = []
  for name, values, fmt in columns:
    values = np.asarray(values)
    if values.shape != (n,):
      raise ValueError(f"column {name}: shape {values.shape}, expected ({n},)")
    cells.append(np.char.mod(fmt, values))
  lines = [",".join(name for name, _, _ in columns)]
  lines += [",".join(row) for row in zip(*cells)]
  return write_text_atomic(path, "\n".join(lines) + "\n")
