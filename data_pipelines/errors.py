"""The error every raw-recording reader raises: `RecordingError(path, field, expected, found)`.

One class for both embodiments, so a builder catches bad robot and bad human recordings alike. It
was first written for the Aria readers and is defined in data_pipelines/aria/errors.py; this module
is where code outside the Aria package should import it from.
"""

from data_pipelines.aria.errors import RecordingError

__all__ = ["RecordingError"]
