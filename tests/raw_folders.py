"""Raw collection folders that carry only collection time, for the hours-accounting tests: robot
episodes (HDF5 with a collection_time_s attribute, a calibration.json beside them) and human
recordings (an MPS folder, a video and <name>_episode.json)."""

import json

import h5py


def robot_folder(root, seconds):
  root.mkdir()
  for i, s in enumerate(seconds):
    with h5py.File(root / f"episode_{i:06d}.hdf5", "w") as f:
      f.attrs["collection_time_s"] = s
  (root / "calibration.json").write_text("{}")
  return root


def human_folder(root, seconds):
  root.mkdir()
  for i, s in enumerate(seconds):
    name = f"episode_{i:06d}"
    (root / f"mps_{name}_vrs" / "slam").mkdir(parents=True)
    (root / f"{name}.mp4").write_bytes(b"")
    (root / f"{name}_episode.json").write_text(json.dumps({"collection_time_s": s}))
  return root
