"""The simulated human: scene, hands through the physics, head camera, and the Aria recording it
writes (read back with the project's own MPS readers)."""

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from data_pipelines.aria import load_mps_recording, rotations, synthetic, undistort
from egomimic_jax import geometry
from egomimic_jax.sim import aria_camera, human_env, human_expert, human_scene, render


@pytest.fixture(scope="module")
def env():
  return human_env.make()


def test_scene_has_two_hands_with_mps_landmarks(env):
  m = env.mj_model
  assert env.landmark_site.shape == (2, 21)
  assert m.nmocap == 4 and m.neq == 2  # two hand targets (welded) and two forearms
  # Only the pads of the hands collide (with the toy, the walls and the table).
  colliding = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in env.hand_geoms
               if m.geom_contype[g]]
  assert sorted(colliding) == sorted(f"{s}/{f}_pad" for s in human_scene.SIDES
                                     for f in ("index", "thumb"))
  # Skin-colored, visible primitives: palm, forearm, fingers.
  assert len(env.hand_geoms) > 30


def test_hands_follow_their_targets_through_the_physics(env):
  """A commanded move of the right hand: MJX agrees with MuJoCo's own C engine, and the hand
  reaches the target (the weld pulls it; nothing teleports)."""
  s = jax.jit(env.reset)(jax.random.key(0))
  target = env.rest_pos.at[1].add(jnp.array([0.08, 0.05, -0.03]))
  quat = jnp.tile(jnp.array([1.0, 0, 0, 0]), (2, 1))
  action = dict(pos=target, quat=quat, finger=jnp.array([0.04, 0.02]), elbow=jnp.zeros((2, 3)))
  step = jax.jit(env.step)
  m, d = env.mj_model, mujoco.MjData(env.mj_model)
  d.qpos[:] = np.asarray(s.data.qpos)
  d.mocap_pos[:] = np.asarray(s.data.mocap_pos)
  d.mocap_quat[:] = np.asarray(s.data.mocap_quat)
  # The C model with the episode's per-environment fields (colors and object templates).
  for k, v in s.fields.items():
    getattr(m, k)[:] = np.asarray(v)
  for _ in range(60):
    s = step(s, action)
    d.mocap_pos[env.mocap_id] = np.asarray(target)
    d.ctrl[:] = np.repeat([0.04, 0.02], 2)
    for _ in range(env.substeps):
      mujoco.mj_step(m, d)
  hand = np.asarray(s.data.xpos[env.hand_body[1]])
  np.testing.assert_allclose(hand, d.xpos[env.hand_body[1]], atol=2e-3)
  np.testing.assert_allclose(hand, np.asarray(target[1]), atol=3e-3)
  fingers = np.asarray(env.observe(s)["finger"])
  np.testing.assert_allclose(fingers, [0.04, 0.02], atol=2e-3)
  assert not bool(s.blowup)


def test_fisheye_rays_project_back_to_their_pixels():
  cal = synthetic.aria_rgb_calibration(64)
  fr = aria_camera.fisheye_rays(cal.params, 64, 64, cal.valid_radius)
  assert 0.5 < fr.valid.mean() < 0.9  # the image circle, not the corners
  ray_cv = np.stack([fr.rays[:, 0], -fr.rays[:, 1], np.ones(len(fr.rays))], -1)
  uv = np.asarray(geometry.fisheye624_project(jnp.asarray(ray_cv, jnp.float32),
                                              jnp.asarray(cal.params, jnp.float32)))
  vv, uu = np.meshgrid(np.arange(64.0), np.arange(64.0), indexing="ij")
  want = np.stack([uu, vv], -1).reshape(-1, 2)
  ok = fr.valid.ravel()
  assert np.abs(uv[ok] - want[ok]).max() < 0.02


def test_upright_view_is_the_pipelines_rotation():
  np.testing.assert_array_equal(aria_camera.R_RGB_UPRIGHT, undistort.R_CAMERA_PINHOLE_CW90)
  T = np.asarray(aria_camera.look_at_upright(jnp.array([0.0, 0.0, 0.5]), jnp.array([0.4, 0.1, 0.0])))
  R = T[:3, :3]
  np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)
  z = np.array([0.4, 0.1, -0.5]) / np.linalg.norm([0.4, 0.1, -0.5])
  np.testing.assert_allclose(R[:, 2], z, atol=1e-6)
  assert abs(R[2, 0]) < 1e-6 and R[2, 1] < 0  # level horizon; image y points down in the world


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
  from experiments import human_recorder
  from experiments.configs import bowl
  cfg = bowl.get_config("smoke")
  cfg.collect.hand.update(batch=1, episode_s=1.0, chunk_s=0.5, rgb_size=40, dropout_rate=0.0,
                          tracking_noise=0.0)
  out = tmp_path_factory.mktemp("human")
  c = human_recorder.HumanCollector(cfg)
  tracks = []
  points = c.collect([0], out, seed=0, tracks_out=tracks)
  return out, c, points, tracks[0]


def test_a_rerun_records_only_what_is_missing_and_matches_a_straight_run(recording, tmp_path):
  """Recording stopped inside episode 1 (its video and hand files written, no trajectory yet) and
  run again re-records episode 1 only and ends with the files of an uninterrupted run."""
  from experiments import collect, human_recorder
  _, c, _, _ = recording
  straight, resumed = tmp_path / "straight", tmp_path / "resumed"
  assert collect.collect_hand(c.cfg, straight, 2, collector=c) == [0, 1]
  assert collect.collect_hand(c.cfg, resumed, 2, collector=c) == [0, 1]
  lay = human_recorder.recording_layout(resumed, human_recorder.episode_name(1))
  lay.closed_loop_trajectory.unlink()  # as a run killed before the last file leaves it
  lay.video.write_bytes(b"cut short")
  kept = lay.video.parent / f"{human_recorder.episode_name(0)}.mp4"
  kept_ns = kept.stat().st_mtime_ns
  assert collect.collect_hand(c.cfg, resumed, 2, collector=c) == [1]
  assert kept.stat().st_mtime_ns == kept_ns
  files = lambda d: sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())
  assert files(resumed) == files(straight)
  for rel in files(straight):
    assert (resumed / rel).read_bytes() == (straight / rel).read_bytes(), rel


def test_videos_written_in_threads_are_the_videos_written_inline(tmp_path):
  """A chunk's frames, one episode per thread, make byte for byte the files written one by one;
  the padding episodes past the writers are not written."""
  from concurrent import futures
  from data_pipelines.aria.rgb_video import RgbVideoWriter
  from experiments import human_recorder
  rng = np.random.default_rng(0)
  chunks = [rng.integers(0, 255, (4, 5, 32, 32, 3), dtype=np.uint8) for _ in range(2)]
  times = [1_000_000_000 + 33_333_333 * (np.arange(5)[None] + 5 * c + np.zeros((4, 1), int))
           for c in range(2)]

  def write(folder, pool):
    writers = [RgbVideoWriter(tmp_path / folder / f"e{b}.mp4") for b in range(3)]
    (tmp_path / folder).mkdir()
    for w in writers:
      w.__enter__()
    for rgb, t in zip(chunks, times):
      human_recorder.write_video_chunk(writers, rgb, t, pool)
    for w in writers:
      w.__exit__(None, None, None)
    return sorted(p.name for p in (tmp_path / folder).iterdir())

  with futures.ThreadPoolExecutor(3) as pool:
    names = write("threads", pool)
  assert write("inline", None) == names == [f"e{b}{x}" for b in range(3)
                                             for x in (".mp4", "_rgb_timestamps.csv")]
  for n in names:
    assert (tmp_path / "threads" / n).read_bytes() == (tmp_path / "inline" / n).read_bytes(), n


def test_recording_reads_back_with_the_mps_readers(recording):
  out, c, _, tracks = recording
  rec = load_mps_recording(out / "mps_episode_000000_vrs")
  t = rec.trajectory.tracking_timestamp_us
  assert len(t) == 120 and np.all(np.diff(t) > 0)
  assert 1e6 / np.median(np.diff(t)) >= 100  # the MPS trajectory rate the pipelines expect
  ht = rec.hand_tracking.tracking_timestamp_us
  assert len(ht) == 30 and abs(1e6 / np.median(np.diff(ht)) - 30) < 0.5
  assert rec.wrist_and_palm.wrist_normal_device is not None  # v2 columns
  assert len(rec.rgb) == 30
  np.testing.assert_array_equal(rec.rgb.capture_timestamp_ns // 1000, ht)
  assert rec.rgb_calibration.image_size == (40, 40)
  frame = rec.rgb.frame(0)
  assert frame.shape == (40, 40, 3) and frame.mean() > 10


def test_recorded_hands_are_the_simulated_hands_in_the_device_frame(recording):
  """Without noise, landmarks read from the files and taken back to the world through the SLAM
  poses are the landmark sites of the simulated hands."""
  out, c, _, tracks = recording
  rec = load_mps_recording(out / "mps_episode_000000_vrs")
  hands = rec.hand_tracking
  traj = rec.trajectory
  # Device poses at the hand times (hand times are trajectory samples: every 4th).
  idx = np.searchsorted(traj.tracking_timestamp_us, hands.tracking_timestamp_us)
  np.testing.assert_array_equal(traj.tracking_timestamp_us[idx], hands.tracking_timestamp_us)
  T_wd = traj.T_world_device[idx]
  valid = hands.confidence > 0
  assert valid.mean() > 0.5
  lm_world = np.einsum("fij,fhlj->fhli", T_wd[:, :3, :3], hands.landmarks_device) \
      + T_wd[:, None, None, :3, 3]
  # The simulator's own landmark sites at the frame steps.
  sites = tracks["landmarks"]
  assert sites.shape == (30, 2, 21, 3)
  err = np.linalg.norm(lm_world - sites, axis=-1)[valid]
  assert np.max(err) < 2e-3
  # The palm (landmark 20) in wrist_and_palm_poses.csv is the same point.
  np.testing.assert_allclose(rec.wrist_and_palm.palm_device[valid],
                             hands.landmarks_device[:, :, 20][valid], atol=1e-6)


def test_recorded_camera_is_the_camera_that_rendered_the_video(recording):
  """The files alone give the pose and lens of each video frame: the SLAM pose at the frame's
  timestamp composed with the calibration's T_device_rgb is the camera the simulator rendered the
  frame from, and the calibration's Fisheye624 parameters are the ones its rays came from. (The
  test above checks the device-frame landmarks, which a wrong T_device_rgb would not disturb.)"""
  out, c, _, tracks = recording
  rec = load_mps_recording(out / "mps_episode_000000_vrs")
  cal = rec.rgb_calibration
  traj = rec.trajectory
  idx = np.searchsorted(traj.tracking_timestamp_us, rec.rgb.capture_timestamp_ns // 1000)
  np.testing.assert_array_equal(traj.tracking_timestamp_us[idx],
                                rec.rgb.capture_timestamp_ns // 1000)
  T_world_rgb_files = traj.T_world_device[idx] @ cal.T_device_camera
  T_world_rgb_sim = tracks["T_world_rgb"][tracks["frame_step"]]
  np.testing.assert_allclose(T_world_rgb_files, T_world_rgb_sim, atol=1e-5)
  np.testing.assert_allclose(cal.params, c.calib.params, rtol=1e-6, atol=1e-6)
  # A frame's rays, rebuilt from the files' intrinsics, are the rays the renderer cast.
  rays = aria_camera.fisheye_rays(cal.params, *cal.image_size, cal.valid_radius)
  np.testing.assert_array_equal(rays.valid, c.fisheye.valid)
  np.testing.assert_allclose(rays.rays, c.fisheye.rays, atol=1e-5)
  # The visible palms project inside the lens's image circle through the files' camera.
  lm = rec.hand_tracking.landmarks_device[:, :, 20]  # (F, 2, 3) palm centres
  T_rgb_device = np.linalg.inv(cal.T_device_camera)
  p = lm @ T_rgb_device[:3, :3].T + T_rgb_device[:3, 3]
  uv = np.asarray(geometry.fisheye624_project(jnp.asarray(p, jnp.float32),
                                              jnp.asarray(cal.params, jnp.float32)))
  seen = rec.hand_tracking.confidence > 0
  assert seen.sum() >= 20 and np.all(p[seen][:, 2] > 0)
  assert np.all(np.linalg.norm(uv[seen] - cal.params[1:3], axis=-1) < cal.valid_radius)


def test_head_moves_and_looks_at_the_table(recording):
  out, _, _, _ = recording
  rec = load_mps_recording(out / "mps_episode_000000_vrs", rgb="none")
  T_wd = rec.trajectory.T_world_device
  T_wr = T_wd @ rec.rgb_calibration.T_device_camera
  # Upright view axis: the sideways sensor's z. It points down at the table.
  view = T_wr[:, :3, 2]
  assert np.all(view[:, 2] < -0.5)
  travel = np.linalg.norm(T_wd[-1, :3, 3] - T_wd[0, :3, 3])
  turn = np.arccos(np.clip(np.dot(view[0], view[-1]), -1, 1))
  assert travel > 1e-3 or turn > 0.01


def test_episode_sidecar_records_collection_time(recording):
  import json
  out, _, points, _ = recording
  meta = json.loads((out / "episode_000000_episode.json").read_text())
  assert meta["embodiment"] == "hand" and meta["points"] == points[0]
  assert meta["collection_time_s"] == pytest.approx(1.0 + 1.0)


@pytest.mark.slow
def test_human_scores_points_about_4x_faster_than_the_robot():
  """A few 10 s human episodes: the human fills and empties the bowl repeatedly (the robot's
  teleoperator scores about 4.8 points per 40 s, docs/PERFORMANCE.md)."""
  env = human_env.make()
  ex = human_expert.HumanExpert(env)
  f = jax.jit(jax.vmap(lambda k: human_expert.episode(env, ex, k, 1200)))
  s, x = f(jax.random.split(jax.random.key(1), 4))
  pts = np.asarray(s.task.points)
  assert not np.any(np.asarray(s.blowup))
  assert pts.mean() >= 2.0, pts


def test_hand_mask_matches_rendered_segmentation(env):
  """The kinematic hand + forearm mask (tracked landmarks, the pipelines' elbow guess) against the
  renderer's hand and forearm pixels in the upright pinhole view, over a human episode."""
  from egomimic_jax.data import masking
  H, W = 96, 128
  focal = 266.5 * H / 480
  K = np.array([[focal, 0, (W - 1) / 2], [0, focal, (H - 1) / 2], [0, 0, 1.0]])
  rm = render.build(env.mj_model, H, W)
  ex = human_expert.HumanExpert(env)
  pos, quat = ex.start_pose()
  s = jax.jit(env.reset)(jax.random.key(3), pos, quat)
  x = jax.jit(ex.init)(s, jax.random.key(4))

  @jax.jit
  def advance(s, x):
    def body(c, _):
      s, x = c
      x, a, T_up = ex.act(x, s)
      return (env.step(s, a), x), T_up
    (s, x), T_up = jax.lax.scan(body, (s, x), None, length=30)
    return s, x, T_up[-1]

  @jax.jit
  def views(s, T_up):
    """Ground truth (H, W) side per pixel (-1 none) and the kinematic masks (2, H, W)."""
    geoms = render.geoms_from_data(s.data, s.fields["geom_size"], s.fields["geom_rgba"])
    fovy = 2 * jnp.degrees(jnp.arctan(H / 2 / focal))
    _, _, seg = render.render(rm, geoms, aria_camera.mj_camera(T_up, fovy), s.light)
    side = jnp.full(env.mj_model.ngeom + 1, -1).at[env.hand_geoms].set(env.hand_geom_side)
    gt = side[seg]
    T_cw = geometry.inv_T(T_up)
    lm = env.observe(s)["landmarks"] @ T_cw[:3, :3].T + T_cw[:3, 3]  # (2, 21, 3)
    up = T_cw[:3, :3] @ jnp.array([0.0, 0.0, 1.0])

    def one(i):
      w, p = lm[i, 5], lm[i, 20]
      elbow = masking.elbow_guess(jnp.zeros(3), jnp.array([1.0, 0, 0]), i, up)
      fore = masking.forearm_direction(w, p, elbow)
      return masking.hand_mask(jnp.asarray(K, jnp.float32), H, W, w, p, lm[i],
                               forearm_dir=fore, valid=p[2] > 0.05)
    return gt, jnp.stack([one(0), one(1)])

  ious = {0: [], 1: []}
  for _ in range(14):
    s, x, T_up = advance(s, x)
    gt, masks = map(np.asarray, views(s, T_up))
    for i in range(2):
      g = gt == i
      if g.sum() >= 30:  # the hand is in view
        ious[i].append((g & masks[i]).sum() / (g | masks[i]).sum())
  means = {h: float(np.mean(v)) for h, v in ious.items() if v}
  print("hand mask IoU vs segmentation", means, {h: len(v) for h, v in ious.items()})
  assert len(means) == 2 and all(v >= 0.8 for v in means.values()), means


def test_new_scene_for_human_data_only():
  """collect.hand.scene_variant="new": the human's table, wall and light differ from the scene the
  robot data is recorded in (the paper's generalization test)."""
  from egomimic_jax.sim.env import SCENE_VARIANTS
  env_new = human_env.make(human_env.HumanEnvConfig(scene_variant="new"))
  s = jax.jit(env_new.reset)(jax.random.key(0))
  table = np.asarray(s.fields["geom_rgba"][env_new.table_geom, :3])
  wall = np.asarray(s.fields["geom_rgba"][env_new.wall_geom, :3])
  np.testing.assert_allclose(table, SCENE_VARIANTS["new"][0], atol=0.081)
  np.testing.assert_allclose(wall, SCENE_VARIANTS["new"][1], atol=1e-6)
  assert np.abs(table - np.asarray(SCENE_VARIANTS["default"][0])).max() > 0.15


def test_recorder_renders_each_frame_with_its_own_episodes_scene(recording):
  """The recorder renders frames in a program of its own, `render_chunk` at a time, each frame
  gathering its episode's geom sizes, colors and light: two episodes' frames match the fisheye
  renderer called on each frame's recorded poses with that episode's scene."""
  _, c, _, _ = recording
  keys = jnp.stack([jax.random.fold_in(jax.random.key(3), i) for i in range(2)])
  carry = c._init(keys)
  s = carry[0]
  fields = {k: s.fields[k].copy() for k in ("geom_size", "geom_rgba")}
  light = jax.tree.map(lambda v: v.copy(), s.light)
  assert not np.allclose(fields["geom_rgba"][0], fields["geom_rgba"][1])  # two scenes
  _, rec = c._run(carry, (fields, light))
  frame = c._sim(c._init(keys))[1]["frame"]
  assert rec["rgb"].shape[:2] == frame["T_world_rgb"].shape[:2]
  for b, f in ((0, 1), (1, 3)):
    geoms = render.Geoms(xpos=frame["geom_xpos"][b, f], xmat=frame["geom_xmat"][b, f],
                         size=fields["geom_size"][b], rgba=fields["geom_rgba"][b])
    light_b = jax.tree.map(lambda v: v[b], light)
    want, _ = aria_camera.render_fisheye(c.rm, c.fisheye, geoms, frame["T_world_rgb"][b, f],
                                         light_b)
    got = np.asarray(rec["rgb"][b, f], np.int32)
    assert np.abs(got - np.asarray(want, np.int32)).max() <= 1
