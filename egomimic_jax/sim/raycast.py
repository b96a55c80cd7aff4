"""Closed-form ray/primitive intersections and surface normals, written for XLA fusion.

Vectors are tuples `(x, y, z)` of broadcastable arrays instead of (..., 3) arrays. A test over
(geoms, rays) is then a chain of elementwise ops on (G, 1, ...) geom terms and (1, P...) ray terms
that XLA fuses into the min-reduction over geoms consuming it, so no (G x rays) array reaches memory.

Rays are `o + t d` with `d` of any length (camera rays keep d_z = -1, so t is depth along the view
axis). Geom terms arrive relative to the geom: `oc = o - geom_pos`, and for oriented primitives the
origin and direction already in the geom's frame (`to_local`). Every `*_t` returns the ray parameter
of the first front-facing surface point beyond `tmin`, or +inf. MuJoCo's renderer culls back faces,
so a geom whose entry point is clipped by the near plane, or that holds the origin, is not hit.

Sizes follow MuJoCo's `geom_size`: sphere (r), capsule (r, half length), ellipsoid (radii), cylinder
(r, half length), box (half sizes), plane (half x, half y; 0 = infinite). Primitive axes are the geom
frame's z axis.
"""

from __future__ import annotations

import jax.numpy as jnp

INF = float("inf")


def dot(a, b):
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def sub(a, b):
  return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a, b):
  return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(a, s):
  return (a[0] * s, a[1] * s, a[2] * s)


def mat_vec(R, v):
  """R v for R given as rows R[i][j] (nested tuples or a (..., 3, 3) array indexed [..., i, j])."""
  return tuple(R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3))


def matT_vec(R, v):
  """R^T v: a vector in R's parent frame expressed in R's frame."""
  return tuple(R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3))


def to_local(R, oc, d):
  """Origin offset and direction in the geom frame whose axes are the columns of R."""
  return matT_vec(R, oc), matT_vec(R, d)


def _first(t, ok, tmin):
  return jnp.where(ok & (t > tmin), t, INF)


def sphere_t(oc, d, dd, inv_dd, r, tmin):
  """dd = |d|^2 and inv_dd = 1 / dd are per ray, shared by all geoms."""
  b = dot(oc, d)
  c = dot(oc, oc) - r * r
  disc = b * b - dd * c
  t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) * inv_dd
  return _first(t, disc >= 0, tmin)


def capsule_t(oc, d, dd, inv_dd, w, r, h, tmin):
  """Capsule of radius r around the segment center +- h w (w unit, in the frame of oc and d).

  The first entry into the infinite cylinder either lies on the body (|axial| <= h) or beyond one
  end, and then the only front face the ray can meet first is that end's cap. The body's hit is
  kept as numerator and denominator, so that its one division has one use: XLA then fuses the whole
  test into the reduction instead of materializing the quotient.
  """
  dw = dot(d, w)
  ow = dot(oc, w)
  od = dot(oc, d)
  oo = dot(oc, oc)
  a = dd - dw * dw
  b = od - ow * dw
  c = oo - ow * ow - r * r
  disc = b * b - a * c
  num = -b - jnp.sqrt(jnp.maximum(disc, 0.0))  # t_body * a
  ya = ow * a + num * dw  # axial coordinate of the body hit, times a (a >= 0)
  on_body = jnp.abs(ya) <= h * a
  cap = jnp.where(ya > 0, h, -h)  # the cap center's axial coordinate
  bc = od - cap * dw  # the cap sphere: oc' = oc - cap w
  cc = oo - 2.0 * cap * ow + h * h - r * r
  disc_c = bc * bc - dd * cc
  t_cap = (-bc - jnp.sqrt(jnp.maximum(disc_c, 0.0))) * inv_dd
  t = jnp.where(on_body, num / a, t_cap)
  return _first(t, (disc >= 0) & (on_body | (disc_c >= 0)), tmin)


def box_t(ol, dl, size, tmin):
  """Slab test in the box frame."""
  tn, tf = -INF, INF
  for i in range(3):
    inv = 1.0 / dl[i]
    t0 = (-size[i] - ol[i]) * inv
    t1 = (size[i] - ol[i]) * inv
    tn = jnp.maximum(tn, jnp.minimum(t0, t1))
    tf = jnp.minimum(tf, jnp.maximum(t0, t1))
  return _first(tn, tn <= tf, tmin)


def plane_t(ol, dl, half_x, half_y, tmin):
  """Plane z = 0 of the geom frame, visible from +z; half sizes of inf make it infinite."""
  t = -ol[2] / dl[2]
  x = ol[0] + t * dl[0]
  y = ol[1] + t * dl[1]
  ok = (dl[2] < 0) & (jnp.abs(x) <= half_x) & (jnp.abs(y) <= half_y)
  return _first(t, ok, tmin)


def ellipsoid_t(ol, dl, size, tmin):
  """Unit-sphere test after scaling the geom frame by 1 / radii."""
  inv = tuple(1.0 / s for s in size)  # per geom: cheap
  o = tuple(ol[i] * inv[i] for i in range(3))
  d = tuple(dl[i] * inv[i] for i in range(3))
  a = dot(d, d)
  b = dot(o, d)
  c = dot(o, o) - 1.0
  disc = b * b - a * c
  t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / a
  return _first(t, disc >= 0, tmin)


def cylinder_t(ol, dl, r, h, tmin):
  """Intersection of the infinite cylinder's interval with the slab |z| <= h, in the geom frame."""
  a = dl[0] * dl[0] + dl[1] * dl[1]
  b = ol[0] * dl[0] + ol[1] * dl[1]
  c = ol[0] * ol[0] + ol[1] * ol[1] - r * r
  disc = b * b - a * c
  sq = jnp.sqrt(jnp.maximum(disc, 0.0))
  inv_a = 1.0 / a
  tc0 = (-b - sq) * inv_a
  tc1 = (-b + sq) * inv_a
  inv = 1.0 / dl[2]
  tz0 = (-h - ol[2]) * inv
  tz1 = (h - ol[2]) * inv
  tn = jnp.maximum(tc0, jnp.minimum(tz0, tz1))
  tf = jnp.minimum(tc1, jnp.maximum(tz0, tz1))
  return _first(tn, (disc >= 0) & (tn <= tf), tmin)


# ---- normals at hit points, in the geom frame (unnormalized) --------------------------------------
def sphere_n(pl, size):
  return pl


def capsule_n(pl, size):
  return (pl[0], pl[1], pl[2] - jnp.clip(pl[2], -size[1], size[1]))


def ellipsoid_n(pl, size):
  return tuple(pl[i] / (size[i] * size[i]) for i in range(3))


def cylinder_n(pl, size):
  rho = jnp.sqrt(pl[0] * pl[0] + pl[1] * pl[1])
  on_cap = jnp.abs(pl[2]) * size[0] > rho * size[1]
  zero = jnp.zeros_like(rho)
  return (jnp.where(on_cap, zero, pl[0]), jnp.where(on_cap, zero, pl[1]),
          jnp.where(on_cap, jnp.sign(pl[2]), zero))


def box_n(pl, size):
  """The face whose normalized coordinate is largest: the one the point lies on."""
  q = [jnp.abs(pl[i]) / size[i] for i in range(3)]
  on_x = (q[0] >= q[1]) & (q[0] >= q[2])
  on_y = ~on_x & (q[1] >= q[2])
  on_z = ~on_x & ~on_y
  zero = jnp.zeros_like(q[0])
  return tuple(jnp.where(on, jnp.sign(pl[i]), zero) for i, on in enumerate((on_x, on_y, on_z)))


def plane_n(pl, size):
  zero = jnp.zeros_like(pl[0])
  return (zero, zero, zero + 1.0)
