"""Batched on-device camera renderer: ray casting against the scene's primitive geoms in JAX.

`build(mj_model, height, width)` reads once what never changes (which geoms are drawn, their types,
materials, the near/far planes, default lights) into a hashable `RenderModel`. `render` is then a
pure function of arrays that MJX keeps on the device (geom poses, per-environment sizes and colors,
a camera pose, lighting), so it jits and vmaps with the physics and never visits the host:

  rm = render.build(mj_model, 120, 160)
  geoms = render.geoms_from_data(mjx_data, size=fields["geom_size"], rgba=fields["geom_rgba"])
  rgb, depth, seg = render.render_cameras(rm, geoms, render.cameras_from_data(rm, mjx_data), light)

What it shares with MuJoCo's OpenGL renderer (`mujoco.Renderer`): pinhole cameras with vertical
field of view `fovy` looking along their -z axis with y up, pixel centers sampled, back faces culled,
geoms nearer than `znear` along the view axis clipped, depth along the view axis, MuJoCo's
material-or-rgba color rule and its visible geom groups (0, 1, 2). Shading: ambient, Lambert and
Blinn-Phong for the model's first (directional) light and for the headlight along the view axis,
evaluated per pixel; shadows from one shadow ray per pixel when `shadows=True`. MuJoCo lights per
vertex and maps shadows, so colors agree closely but not exactly. No transparency (alpha 0 hides a
geom), textures or reflections.

Speed: each type group of geoms is one fused elementwise test over (geoms, pixels) feeding a min
over geoms. The min runs over int32 keys that pack the hit distance's float bits with the geom's
index in the low bits (positive floats order like their bit patterns), so one reduction yields both
depth and geom, and shading runs once per pixel on the winner.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax.sim import raycast as rc

PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = (
    int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX))
SUPPORTED_TYPES = (PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX)
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's geom rgba default: "use the material's color"
_INF_BITS = 0x7F800000  # float32 +inf as int32: every finite positive distance packs below it
_SHADOW_EPS = 5e-4  # m along the normal: above the packed depth's rounding (~2^-17 relative)


class Geoms(NamedTuple):
  """Per-environment geom state in the world frame (all G geoms of the MjModel)."""
  xpos: jax.Array  # (G, 3)
  xmat: jax.Array  # (G, 3, 3) or (G, 9), columns = geom axes
  size: jax.Array  # (G, 3) MuJoCo geom_size
  rgba: jax.Array  # (G, 4) MuJoCo geom_rgba (default gray -> material color)


class Camera(NamedTuple):
  """A MuJoCo camera in the world frame: looks along -z of `mat`, y up."""
  pos: jax.Array  # (3,)
  mat: jax.Array  # (3, 3) or (9,)
  fovy: jax.Array  # () vertical field of view, degrees


class Light(NamedTuple):
  """Lighting; each intensity a scalar or (3,) rgb; vmap over environments for randomization."""
  dir: jax.Array  # (3,) world direction the directional light travels in
  diffuse: jax.Array  # () or (3,)
  ambient: jax.Array  # () or (3,) total ambient (MuJoCo: headlight's + lights')
  headlight: jax.Array  # () or (3,) diffuse of the light along the camera's view axis
  specular: jax.Array  # () or (3,) the directional light's specular
  headlight_specular: jax.Array  # () or (3,)


@dataclasses.dataclass(frozen=True)
class RenderModel:
  """Static, hashable description of what is drawn and how (a jit static argument)."""
  height: int
  width: int
  geom_ids: tuple[int, ...]  # MjModel ids of the drawn geoms, sorted by type group
  groups: tuple[tuple[int, int, int], ...]  # (geom type, start, stop) slices of geom_ids
  mat_rgba: tuple[tuple[float, float, float, float] | None, ...]  # per drawn geom
  # Per drawn geom (specular, shininess, emission) of its material, MuJoCo's defaults without one.
  mat_shading: tuple[tuple[float, float, float], ...]
  znear: float
  zfar: float  # also the depth of background pixels, as MuJoCo reports it
  cam_fovy: tuple[float, ...]  # per MjModel camera, degrees
  light: tuple  # default Light as nested tuples
  background: tuple[float, float, float] = (0.0, 0.0, 0.0)
  shadows: bool = False
  # Write the per-pixel nearest-hit key to memory before shading (jax.lax.optimization_barrier):
  # XLA then cannot fuse the ray-geom tests into each of the key's consumers. Same images; a
  # candidate for the GPU's slow compile of the collection's cameras (bench_collect_render.py).
  key_barrier: bool = False

  @property
  def id_bits(self) -> int:
    return max(1, (len(self.geom_ids) - 1).bit_length())


def build(mj_model: mujoco.MjModel, height: int, width: int, *, shadows: bool = False,
          geom_groups=(0, 1, 2), background=(0.0, 0.0, 0.0)) -> RenderModel:
  """The static description of `mj_model`'s drawn geoms for images of `height` x `width`.

  Geoms are drawn when their group is in `geom_groups` (MuJoCo's default visible groups) and their
  resolved alpha is nonzero; planes with size 0 are infinite, as in MuJoCo.
  """
  m = mj_model
  rgba = _resolve_rgba_np(m)
  ids_by_type = {}
  for g in range(m.ngeom):
    if m.geom_group[g] not in geom_groups or rgba[g, 3] == 0:
      continue
    t = int(m.geom_type[g])
    if t not in SUPPORTED_TYPES:
      raise ValueError(f"render.build: geom {g} "
                       f"({mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)}) has type {t}; "
                       f"expected one of {SUPPORTED_TYPES} (plane, sphere, capsule, ellipsoid, "
                       "cylinder, box)")
    ids_by_type.setdefault(t, []).append(g)
  geom_ids, groups = [], []
  for t in SUPPORTED_TYPES:
    if t in ids_by_type:
      groups.append((t, len(geom_ids), len(geom_ids) + len(ids_by_type[t])))
      geom_ids += ids_by_type[t]
  if not geom_ids:
    raise ValueError("render.build: the model has no drawable geom (visible group, alpha > 0)")
  matid = [int(m.geom_matid[g]) for g in geom_ids]
  mat_rgba = tuple(tuple(float(x) for x in m.mat_rgba[k]) if k >= 0 else None for k in matid)
  mat_shading = tuple((float(m.mat_specular[k]), float(m.mat_shininess[k]),
                       float(m.mat_emission[k])) if k >= 0 else (0.5, 0.5, 0.0) for k in matid)
  extent = float(m.stat.extent)
  light = default_light(m)
  return RenderModel(
      height=int(height), width=int(width), geom_ids=tuple(geom_ids), groups=tuple(groups),
      mat_rgba=mat_rgba, mat_shading=mat_shading, znear=float(m.vis.map.znear) * extent,
      zfar=float(m.vis.map.zfar) * extent, cam_fovy=tuple(float(f) for f in m.cam_fovy),
      light=tuple(tuple(np.atleast_1d(np.asarray(x, float)).tolist()) for x in light),
      background=tuple(float(c) for c in background), shadows=bool(shadows))


def _resolve_rgba_np(m: mujoco.MjModel) -> np.ndarray:
  """MuJoCo's rule: a geom with a material and the default rgba takes the material's rgba."""
  rgba = np.array(m.geom_rgba, np.float64)
  use_mat = (m.geom_matid >= 0) & np.all(np.isclose(rgba, _DEFAULT_RGBA), axis=1)
  rgba[use_mat] = m.mat_rgba[m.geom_matid[use_mat]]
  return rgba


def default_light(mj_model: mujoco.MjModel) -> Light:
  """The model's first light (direction, diffuse, specular) and headlight; ambient is their sum."""
  m = mj_model
  head = m.vis.headlight
  on = float(head.active != 0)
  ambient = np.asarray(head.ambient, np.float32) * on
  if m.nlight:
    direction = np.asarray(m.light_dir[0], np.float32)
    diffuse = np.asarray(m.light_diffuse[0], np.float32)
    specular = np.asarray(m.light_specular[0], np.float32)
    ambient = ambient + np.asarray(m.light_ambient, np.float32).sum(0)
  else:
    direction, diffuse = np.array([0.0, 0.0, -1.0], np.float32), np.zeros(3, np.float32)
    specular = np.zeros(3, np.float32)
  return Light(dir=direction, diffuse=diffuse, ambient=ambient,
               headlight=np.asarray(head.diffuse, np.float32) * on, specular=specular,
               headlight_specular=np.asarray(head.specular, np.float32) * on)


def as_light(rm: RenderModel, light=None) -> Light:
  """A `Light` from None (the model's), a `Light`, or a mapping with some of its fields."""
  if isinstance(light, Light):
    return light
  base = dict(zip(Light._fields, (np.asarray(x, np.float32) for x in rm.light)))
  if light is not None:
    if not isinstance(light, Mapping):
      raise TypeError(f"render: light must be a Light, a mapping or None; got {type(light)}")
    unknown = set(light) - set(Light._fields)
    if unknown:
      raise ValueError(f"render: unknown light fields {sorted(unknown)}; expected {Light._fields}")
    base.update(light)
  return Light(**base)


def geoms_from_data(data, size, rgba) -> Geoms:
  """Geoms from MuJoCo/MJX data (geom_xpos, geom_xmat) and (per-environment) geom_size, geom_rgba."""
  return Geoms(xpos=data.geom_xpos, xmat=data.geom_xmat, size=size, rgba=rgba)


def cameras_from_data(rm: RenderModel, data, cam_ids=None) -> Camera:
  """Cameras `cam_ids` (default: all of the model's) stacked on a leading axis."""
  ids = np.arange(len(rm.cam_fovy)) if cam_ids is None else np.asarray(cam_ids)
  return Camera(pos=jnp.asarray(data.cam_xpos)[ids], mat=jnp.asarray(data.cam_xmat)[ids],
                fovy=jnp.asarray(np.asarray(rm.cam_fovy, np.float32)[ids]))


def _pixel_rays(rm: RenderModel, fovy):
  """(P,) x and y of camera-frame rays (x, y, -1) through pixel centers, row-major from the top."""
  h, w = rm.height, rm.width
  inv_f = jnp.tan(jnp.deg2rad(fovy) / 2) / (0.5 * h)
  jj, ii = np.meshgrid(np.arange(w) + 0.5 - w / 2, h / 2 - np.arange(h) - 0.5)
  return (jnp.asarray(jj.ravel(), jnp.float32) * inv_f, jnp.asarray(ii.ravel(), jnp.float32) * inv_f)


def _group_t(typ, oc, R, size, d, dd, inv_dd, tmin):
  """(Gk, rays) hit distances for one type group; oc, R, size hold (Gk, 1) or (Gk, rays) terms."""
  if typ == SPHERE:
    return rc.sphere_t(oc, d, dd, inv_dd, size[0], tmin)
  if typ == CAPSULE:
    return rc.capsule_t(oc, d, dd, inv_dd, (R[0][2], R[1][2], R[2][2]), size[0], size[1], tmin)
  ol, dl = rc.to_local(R, oc, d)
  if typ == BOX:
    return rc.box_t(ol, dl, size, tmin)
  if typ == PLANE:
    inf_if_0 = lambda s: jnp.where(s > 0, s, rc.INF)
    return rc.plane_t(ol, dl, inf_if_0(size[0]), inf_if_0(size[1]), tmin)
  if typ == ELLIPSOID:
    return rc.ellipsoid_t(ol, dl, size, tmin)
  if typ == CYLINDER:
    return rc.cylinder_t(ol, dl, size[0], size[1], tmin)
  raise ValueError(f"render: unsupported geom type {typ}")


_NORMALS = {PLANE: rc.plane_n, SPHERE: rc.sphere_n, CAPSULE: rc.capsule_n,
            ELLIPSOID: rc.ellipsoid_n, CYLINDER: rc.cylinder_n, BOX: rc.box_n}


def _cols(x):
  """(Gk, 3) -> tuple of (Gk, 1) columns, the geom side of a (geoms, rays) broadcast."""
  return tuple(x[:, i:i + 1] for i in range(x.shape[1]))


def _mat_cols(R):
  """(Gk, 3, 3) -> nested rows R[i][j] of (Gk, 1) terms."""
  return tuple(tuple(R[:, i, j:j + 1] for j in range(3)) for i in range(3))


def _resolve_rgba(rm: RenderModel, rgba):
  """MuJoCo's material rule applied to (Gr, 4) per-environment rgba of the drawn geoms."""
  has_mat = np.array([m is not None for m in rm.mat_rgba])
  if not has_mat.any():
    return rgba
  mat = np.array([m if m is not None else _DEFAULT_RGBA for m in rm.mat_rgba], np.float32)
  is_default = jnp.all(jnp.abs(rgba - np.float32(_DEFAULT_RGBA)) < 1e-6, axis=-1)
  return jnp.where((has_mat & is_default)[:, None], mat, rgba)


def render(rm: RenderModel, geoms: Geoms, cam: Camera, light=None, rays=None):
  """One camera image of one environment.

  rays: None for the pinhole of `cam.fovy`, else (H * W, 2) float32 x, y of camera-frame rays
  (x, y, -1) per pixel, row-major (any central projection whose rays lie within 90 degrees of the
  view axis, e.g. a fisheye lens: see sim/aria_camera.py); depth stays along the view axis.

  Returns rgb (H, W, 3) uint8, depth (H, W) float32 in meters along the camera's view axis (zfar
  where nothing is hit, like MuJoCo's depth), seg (H, W) int32 MjModel geom id (-1 = nothing).
  """
  light = as_light(rm, light)
  f32 = lambda x: jnp.asarray(x, jnp.float32)
  ids = np.asarray(rm.geom_ids)
  Rc = f32(cam.mat).reshape(3, 3)
  # Everything in the camera frame: a camera ray is then (x, y, -1) and its t is the depth.
  pos = (f32(geoms.xpos)[ids] - f32(cam.pos)) @ Rc  # (Gr, 3)
  mat = jnp.einsum("ji,gjk->gik", Rc, f32(geoms.xmat)[ids].reshape(-1, 3, 3))  # (Gr, 3, 3)
  size = f32(geoms.size)[ids]
  rgba = _resolve_rgba(rm, f32(geoms.rgba)[ids])
  # A geom hidden per environment (alpha 0) gets an infinite near plane: it can never be hit.
  tmin = jnp.where(rgba[:, 3:4] > 0, rm.znear, rc.INF)  # (Gr, 1)

  if rays is None:
    dx, dy = _pixel_rays(rm, cam.fovy)
  else:
    rays = f32(rays)
    dx, dy = rays[:, 0], rays[:, 1]
  d = (dx, dy, -1.0)
  dd = dx * dx + dy * dy + 1.0
  inv_dd = 1.0 / dd
  id_mask = (1 << rm.id_bits) - 1
  key = None
  for typ, a, b in rm.groups:
    oc = _cols(-pos[a:b])
    t = _group_t(typ, oc, _mat_cols(mat[a:b]), _cols(size[a:b]), d, dd, inv_dd, tmin[a:b])  # (Gk, P)
    gid = np.arange(a, b, dtype=np.int32)[:, None]
    k = jnp.min((jax.lax.bitcast_convert_type(t, jnp.int32) & ~id_mask) | gid, axis=0)
    key = k if key is None else jnp.minimum(key, k)
  if rm.key_barrier:
    key = jax.lax.optimization_barrier(key)

  r = jnp.minimum(key & id_mask, len(ids) - 1)
  depth = jax.lax.bitcast_convert_type(key & ~id_mask, jnp.float32)
  hit = (key < _INF_BITS) & (depth < rm.zfar)
  depth = jnp.where(hit, depth, rm.zfar)

  # Shading, once per pixel: gather the winner's pose and material from one small table.
  shading = np.asarray(rm.mat_shading, np.float32)  # (Gr, 3) specular, shininess, emission
  table = jnp.concatenate([pos, mat.reshape(-1, 9), size, rgba[:, :3], shading], axis=1)
  g = table[r]  # (P, 21)
  gpos = (g[:, 0], g[:, 1], g[:, 2])
  gR = tuple(tuple(g[:, 3 + 3 * i + j] for j in range(3)) for i in range(3))
  gsize = (g[:, 12], g[:, 13], g[:, 14])
  x = (depth * dx, depth * dy, -depth)
  pl = rc.matT_vec(gR, rc.sub(x, gpos))
  gtype = jnp.asarray(np.array([t for t, a, b in rm.groups for _ in range(a, b)], np.int32))[r]
  nl = None
  for typ, _, _ in rm.groups:
    n = _NORMALS[typ](pl, gsize)
    nl = n if nl is None else tuple(jnp.where(gtype == typ, n[i], nl[i]) for i in range(3))
  n = rc.mat_vec(gR, nl)
  n = rc.scale(n, jax.lax.rsqrt(jnp.maximum(rc.dot(n, n), 1e-20)))

  L = Rc.T @ (f32(light.dir) / jnp.linalg.norm(f32(light.dir)))  # camera frame
  to_light = (-L[0], -L[1], -L[2])
  lambert = jnp.maximum(rc.dot(n, to_light), 0.0)
  if rm.shadows:
    lambert = lambert * _lit(rm, x, n, to_light, pos, mat, size, tmin)
  head = jnp.maximum(n[2], 0.0)  # the headlight shines along -z of the camera
  # Blinn-Phong with a local viewer and OpenGL's exponent (128 x MuJoCo's shininess).
  to_eye = rc.scale(x, -jax.lax.rsqrt(jnp.maximum(dd, 1e-20)) / jnp.maximum(depth, 1e-20))
  expo = 128.0 * g[:, 19]

  def spec(to_l, facing):
    hv = rc.add(to_eye, to_l)
    nh = rc.dot(n, hv) * jax.lax.rsqrt(jnp.maximum(rc.dot(hv, hv), 1e-20))
    return jnp.where(facing > 0, jnp.power(jnp.maximum(nh, 1e-6), expo), 0.0) * g[:, 18]

  col = lambda v: f32(v)[..., None]  # () or (3,) -> broadcast against (3, P)
  albedo = g[:, 15:18].T
  color = (albedo * (col(light.ambient) + col(light.diffuse) * lambert
                     + col(light.headlight) * head + g[:, 20])
           + col(light.specular) * spec(to_light, lambert)
           + col(light.headlight_specular) * spec((0.0, 0.0, 1.0), head))
  color = jnp.clip(color, 0.0, 1.0)
  color = jnp.where(hit, color, np.asarray(rm.background, np.float32)[:, None])
  rgb = jnp.round(color.T * 255.0).astype(jnp.uint8).reshape(rm.height, rm.width, 3)
  seg = jnp.where(hit, jnp.asarray(ids, jnp.int32)[r], -1).reshape(rm.height, rm.width)
  return rgb, depth.reshape(rm.height, rm.width), seg


def _lit(rm, x, n, to_light, pos, mat, size, tmin):
  """(P,) 1 where the ray from the surface point toward the light meets no drawn geom, else 0."""
  o = tuple(x[i] + _SHADOW_EPS * n[i] for i in range(3))
  d = tuple(jnp.full((1,), c) for c in to_light)
  hidden = jnp.where(jnp.isfinite(tmin), 0.0, rc.INF)  # per-environment hidden geoms stay hidden
  t_any = None
  for typ, a, b in rm.groups:
    oc = tuple(o[i][None, :] - pos[a:b, i:i + 1] for i in range(3))
    t = _group_t(typ, oc, _mat_cols(mat[a:b]), _cols(size[a:b]), d, 1.0, 1.0, hidden[a:b])
    t = jnp.min(t, axis=0)
    t_any = t if t_any is None else jnp.minimum(t_any, t)
  return (t_any == rc.INF).astype(jnp.float32)


def render_cameras(rm: RenderModel, geoms: Geoms, cams: Camera, light=None):
  """All cameras (leading axis N of `cams`) of one environment: (N, H, W, 3), (N, H, W), (N, H, W)."""
  light = as_light(rm, light)
  return jax.vmap(lambda c: render(rm, geoms, c, light))(cams)


def render_batch(rm: RenderModel, geoms: Geoms, cams: Camera, light=None, *, chunk: int = 0):
  """Environments (leading axis B of every array) x cameras (axis 1 of `cams`).

  `light`: None for the model's lighting, else a `Light` or a mapping of some of its fields (the
  environment's randomized `dir`, `diffuse`, `ambient`) whose every array has the batch axis; fields
  it leaves out take the model's values. `chunk` > 0 renders that many environments at a time
  (lax.map) to bound memory. Returns (B, N, H, W, 3), (B, N, H, W), (B, N, H, W).
  """
  if isinstance(light, Light):
    light = light._asdict()
  light = {} if light is None else dict(light)
  one = lambda g, c, l: render_cameras(rm, g, c, l)
  n_env = jax.tree.leaves(geoms)[0].shape[0]
  if chunk and chunk < n_env:
    return jax.lax.map(lambda a: one(*a), (geoms, cams, light), batch_size=chunk)
  return jax.vmap(one)(geoms, cams, light)
