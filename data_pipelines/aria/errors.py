"""The one exception raised for a recording that does not match the format it claims."""

from __future__ import annotations

import os


class RecordingError(ValueError):
  """A raw recording file is missing, malformed or inconsistent.

  The message always names the file, the field (column, JSON key, or "file" for the file as a whole)
  and what was expected, so a bad recording can be fixed without reading the reader's code.
  """

  def __init__(self, path: str | os.PathLike, field: str, expected: str, found: str | None = None):
    self.path = str(path)
    self.field = field
    self.expected = expected
    self.found = found
    msg = f"{self.path}: {field}: expected {expected}"
    if found is not None:
      msg += f"; found {found}"
    super().__init__(msg)

  def __reduce__(self):
    # Rebuilt from its four fields: an episode read in a worker process raises it across a pipe.
    return type(self), (self.path, self.field, self.expected, self.found)
