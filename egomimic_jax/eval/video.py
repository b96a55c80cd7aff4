"""MP4 videos of recorded rollouts: the head camera with the predicted chunk's end-effector path.

Each frame: left, the video camera (cam_high at RolloutConfig.video_hw) with the path both TCPs
take through the latest predicted joint chunk (forward kinematics of the chunk through the rig's
nominal T_camera_base, projected with the video image's K): thick over the part that is executed,
thin beyond it, a dot at the target of this step; right, the image the policy was given at that
inference (visual mode applied), scaled to the same height. Left arm magenta, right arm orange.

  path = write_rollout(out / "egomimic_ep0.mp4", video, T_camera_base, K, offsets, execute_steps)

Written with OpenCV's VideoWriter ('mp4v'), host side, after the rollout.
"""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from egomimic_jax.data import robot_pose

ARM_COLORS = ((255, 60, 255), (255, 150, 0))  # RGB: left magenta, right orange (bowls render cyan)


def project(points, K):
  """(..., 3) camera-frame points -> (..., 2) pixels (u, v), (...,) bool in front of the camera."""
  p = np.asarray(points, np.float64)
  z = p[..., 2]
  safe = np.where(z > 1e-6, z, 1.0)
  uv = np.stack([K[0, 0] * p[..., 0] / safe + K[0, 2], K[1, 1] * p[..., 1] / safe + K[1, 2]], -1)
  return uv, z > 1e-6


def chunk_paths(chunks, T_camera_base, K):
  """(I, C, 14) joint chunks -> (I, C, 2, 2) pixel paths of both TCPs, (I, C, 2) in front."""
  tcp = robot_pose.tcp_in_camera(np.asarray(chunks, np.float32), T_camera_base)  # (I, C, 2, 3)
  return project(tcp, np.asarray(K, np.float64))


def _scale_to(image, height: int):
  h, w = image.shape[:2]
  return cv2.resize(image, (max(1, round(w * height / h)), height), interpolation=cv2.INTER_NEAREST)


def _put_text(canvas, text: str) -> None:
  """White text along the top, shrunk to fit the image's width."""
  font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
  w = cv2.getTextSize(text, font, scale, 1)[0][0]
  scale *= min(1.0, (canvas.shape[1] - 8) / max(w, 1))
  h = cv2.getTextSize(text, font, scale, 1)[0][1]
  cv2.putText(canvas, text, (4, 4 + h), font, scale, (255, 255, 255), 1, cv2.LINE_AA)


def compose(video: dict, T_camera_base, K, offsets, execute_steps: int, title: str = "",
            scale: int = 1, control_hz: float = 50.0) -> np.ndarray:
  """A recorded episode (rollout.PolicyResults.videos entry) -> (F, H, W', 3) uint8 RGB frames."""
  frames = np.asarray(video["frames"])
  uv, front = chunk_paths(video["chunks"], T_camera_base, K)
  offsets = np.asarray(offsets)
  infer_t = np.asarray(video["infer_t"])
  out = []
  for f, img in enumerate(frames):
    t = int(video["frame_t"][f])
    i = max(0, int(np.searchsorted(infer_t, t, side="right")) - 1)
    canvas = np.ascontiguousarray(cv2.resize(img, None, fx=scale, fy=scale,
                                             interpolation=cv2.INTER_NEAREST))
    d = t - int(infer_t[i])
    executed = offsets < execute_steps
    for a in range(2):
      pts = uv[i, :, a] * scale
      ok = front[i, :, a]
      for k in range(len(offsets) - 1):
        if ok[k] and ok[k + 1]:
          thick = 2 if executed[k + 1] else 1
          p0, p1 = (tuple(np.round(pts[i_]).astype(int)) for i_ in (k, k + 1))
          cv2.line(canvas, p0, p1, ARM_COLORS[a], thick * max(1, scale // 2), cv2.LINE_AA)
      # The target of this step: between the chunk steps around d.
      j = int(np.clip(np.searchsorted(offsets, d, side="right") - 1, 0, len(offsets) - 1))
      if ok[j]:
        cv2.circle(canvas, tuple(np.round(pts[j]).astype(int)), 2 * max(1, scale // 2) + 1,
                   ARM_COLORS[a], -1, cv2.LINE_AA)
    label = f"{title} t={t / control_hz:.1f}s points={int(video['frame_points'][f])}"
    _put_text(canvas, label)
    if video.get("inputs") is not None:
      policy_input = _scale_to(np.asarray(video["inputs"][i]), canvas.shape[0])
      canvas = np.concatenate([canvas, policy_input], 1)
    out.append(canvas)
  return np.stack(out)


def write_mp4(path, frames, fps: float) -> pathlib.Path:
  """(F, H, W, 3) uint8 RGB -> an MP4 file (even sizes: codecs want them)."""
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  frames = np.asarray(frames, np.uint8)
  H, W = frames.shape[1] // 2 * 2, frames.shape[2] // 2 * 2
  w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
  if not w.isOpened():
    raise OSError(f"{path}: OpenCV could not open an mp4v VideoWriter")
  try:
    for f in frames:
      w.write(cv2.cvtColor(np.ascontiguousarray(f[:H, :W]), cv2.COLOR_RGB2BGR))
  finally:
    w.release()
  return path


def write_rollout(path, video: dict, T_camera_base, K, offsets, execute_steps: int,
                  fps: float = 10.0, title: str = "", scale: int = 1,
                  control_hz: float = 50.0) -> pathlib.Path:
  frames = compose(video, T_camera_base, K, offsets, execute_steps, title, scale, control_hz)
  return write_mp4(path, frames, fps)


def read_mp4(path) -> np.ndarray:
  """(F, H, W, 3) uint8 RGB frames of a video file (tests, checks)."""
  cap = cv2.VideoCapture(str(path))
  frames = []
  while True:
    ok, f = cap.read()
    if not ok:
      break
    frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
  cap.release()
  return np.stack(frames) if frames else np.zeros((0, 0, 0, 3), np.uint8)
