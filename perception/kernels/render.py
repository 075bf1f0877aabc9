"""Warp kernels of the batched scene renderer (host: `perception.renderer.SceneRenderer`):
per-particle pixel boxes and the ray-cast render of depth and normals. `@wp.kernel`/`@wp.func` only.

Conventions: P particles (whole-scene hypotheses) of K objects each; a render is (z, nx, ny, nz) per
pixel, z = 0 where nothing is hit, the unit normal in the camera frame and turned to face the
camera. Pixel boxes are vec4i (u0, v0, u1, v1), end-exclusive; an empty box has u0 >= u1. The ray
conventions are those of `kernels.shared`.
"""

import warp as wp

from goalscene.perception.kernels.shared import NO_HIT, face_camera, pixel_dir, static_hit, support_hit


@wp.func
def ratio_lo(c: float, r: float, z0: float, z1: float) -> float:
    # smallest (x / z) over x in [c - r, c + r], z in [z0, z1], z0 > 0
    if c - r < 0.0:
        return (c - r) / z0
    return (c - r) / z1


@wp.func
def ratio_hi(c: float, r: float, z0: float, z1: float) -> float:
    if c + r > 0.0:
        return (c + r) / z0
    return (c + r) / z1


@wp.func
def sphere_box(
    c: wp.vec3, r: float, fx: float, fy: float, cx: float, cy: float, width: int, height: int, near: float
) -> wp.vec4i:
    """Conservative pixel box of a sphere (centre c, radius r, camera frame); see camera.sphere_pixel_box."""
    if c[2] + r <= near:
        return wp.vec4i(0, 0, 0, 0)
    if c[2] - r <= near:
        return wp.vec4i(0, 0, width, height)
    z0 = c[2] - r
    z1 = c[2] + r
    u0 = int(wp.floor(fx * ratio_lo(c[0], r, z0, z1) + cx)) - 1
    u1 = int(wp.ceil(fx * ratio_hi(c[0], r, z0, z1) + cx)) + 2
    v0 = int(wp.floor(fy * ratio_lo(c[1], r, z0, z1) + cy)) - 1
    v1 = int(wp.ceil(fy * ratio_hi(c[1], r, z0, z1) + cy)) + 2
    u0 = wp.max(u0, 0)
    v0 = wp.max(v0, 0)
    u1 = wp.min(u1, width)
    v1 = wp.min(v1, height)
    if u0 >= u1 or v0 >= v1:
        return wp.vec4i(0, 0, 0, 0)
    return wp.vec4i(u0, v0, u1, v1)


@wp.func
def box_corners_box(
    R: wp.mat33,
    t: wp.vec3,
    lo: wp.vec3,
    hi: wp.vec3,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    height: int,
    near: float,
) -> wp.vec4i:
    """Pixel box of the 8 projected corners of the model-frame AABB [lo, hi] posed by (R, t); exact
    for the box's projection, so conservative for the mesh. The whole image if a corner is behind `near`."""
    umin = float(1.0e9)
    umax = float(-1.0e9)
    vmin = float(1.0e9)
    vmax = float(-1.0e9)
    behind = int(0)
    for c in range(8):
        x = lo[0]
        y = lo[1]
        z = lo[2]
        if c % 2 == 1:
            x = hi[0]
        if (c / 2) % 2 == 1:
            y = hi[1]
        if c / 4 == 1:
            z = hi[2]
        q = R * wp.vec3(x, y, z) + t
        if q[2] <= near:
            behind = 1
        else:
            pu = fx * q[0] / q[2] + cx
            pv = fy * q[1] / q[2] + cy
            umin = wp.min(umin, pu)
            umax = wp.max(umax, pu)
            vmin = wp.min(vmin, pv)
            vmax = wp.max(vmax, pv)
    if behind != 0:
        return wp.vec4i(0, 0, width, height)
    u0 = wp.max(int(wp.floor(umin)) - 1, 0)
    v0 = wp.max(int(wp.floor(vmin)) - 1, 0)
    u1 = wp.min(int(wp.ceil(umax)) + 2, width)
    v1 = wp.min(int(wp.ceil(vmax)) + 2, height)
    if u0 >= u1 or v0 >= v1:
        return wp.vec4i(0, 0, 0, 0)
    return wp.vec4i(u0, v0, u1, v1)


@wp.kernel
def prepare_particles(
    T_camera_objects: wp.array2d(dtype=wp.mat44),
    radius: wp.array(dtype=float),
    bounds_lo: wp.array(dtype=wp.vec3),
    bounds_hi: wp.array(dtype=wp.vec3),
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    height: int,
    R_object_camera: wp.array2d(dtype=wp.mat33),
    origin_object: wp.array2d(dtype=wp.vec3),
    boxes: wp.array2d(dtype=wp.vec4i),
    roi: wp.array(dtype=wp.vec4i),
):
    """Per particle: each object's camera-to-object rotation, the camera origin in the object frame,
    its pixel box (that of its bounding sphere cut by that of its posed AABB's corners), and the union
    box of the particle (its region of interest)."""
    p = wp.tid()
    K = T_camera_objects.shape[1]
    ru0 = int(width)
    rv0 = int(height)
    ru1 = int(0)
    rv1 = int(0)
    for k in range(K):
        T = T_camera_objects[p, k]
        R = wp.mat33(T[0, 0], T[0, 1], T[0, 2], T[1, 0], T[1, 1], T[1, 2], T[2, 0], T[2, 1], T[2, 2])
        t = wp.vec3(T[0, 3], T[1, 3], T[2, 3])
        Rt = wp.transpose(R)
        R_object_camera[p, k] = Rt
        origin_object[p, k] = -(Rt * t)
        b = sphere_box(t, radius[k], fx, fy, cx, cy, width, height, 1.0e-3)
        if b[0] < b[2]:
            a = box_corners_box(R, t, bounds_lo[k], bounds_hi[k], fx, fy, cx, cy, width, height, 1.0e-3)
            b = wp.vec4i(wp.max(a[0], b[0]), wp.max(a[1], b[1]), wp.min(a[2], b[2]), wp.min(a[3], b[3]))
            if b[0] >= b[2] or b[1] >= b[3]:
                b = wp.vec4i(0, 0, 0, 0)
        boxes[p, k] = b
        if b[0] < b[2]:
            ru0 = wp.min(ru0, b[0])
            rv0 = wp.min(rv0, b[1])
            ru1 = wp.max(ru1, b[2])
            rv1 = wp.max(rv1, b[3])
    if ru0 >= ru1:
        roi[p] = wp.vec4i(0, 0, 0, 0)
    else:
        roi[p] = wp.vec4i(ru0, rv0, ru1, rv1)


@wp.func
def cast_scene(
    p: int,
    u: int,
    v: int,
    d: wp.vec3,
    mesh_ids: wp.array(dtype=wp.uint64),
    R_object_camera: wp.array2d(dtype=wp.mat33),
    origin_object: wp.array2d(dtype=wp.vec3),
    boxes: wp.array2d(dtype=wp.vec4i),
    use_boxes: int,
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
) -> wp.vec4:
    """Nearest hit of pixel (u, v)'s ray in particle p: (z, normal), z = 0 where nothing is hit.

    The static scene (`static_hit`) is the first candidate; with `use_boxes`, an object is only
    cast against where the pixel lies in its sphere box."""
    s = static_hit(u, v, d, plane, extent, has_plane, static_img, has_static)
    best = s[0]
    n = wp.vec3(s[1], s[2], s[3])
    K = mesh_ids.shape[0]
    for k in range(K):
        inside = True
        if use_boxes != 0:
            b = boxes[p, k]
            inside = u >= b[0] and u < b[2] and v >= b[1] and v < b[3]
        if inside:
            Rt = R_object_camera[p, k]
            q = wp.mesh_query_ray(mesh_ids[k], origin_object[p, k], Rt * d, best)
            if q.result and q.t > 0.0 and q.t < best:
                best = q.t
                n = face_camera(wp.transpose(Rt) * q.normal, d)
    if best >= NO_HIT:
        return wp.vec4(0.0, 0.0, 0.0, 0.0)
    return wp.vec4(best, n[0], n[1], n[2])


@wp.kernel
def render_images(
    mesh_ids: wp.array(dtype=wp.uint64),
    R_object_camera: wp.array2d(dtype=wp.mat33),
    origin_object: wp.array2d(dtype=wp.vec3),
    boxes: wp.array2d(dtype=wp.vec4i),
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    depth: wp.array3d(dtype=float),
    normals: wp.array3d(dtype=wp.vec3),
):
    """Render (P, H, W) depth [m] and camera-frame normals of every particle."""
    p, v, u = wp.tid()
    d = pixel_dir(u, v, fx, fy, cx, cy)
    h = cast_scene(
        p, u, v, d, mesh_ids, R_object_camera, origin_object, boxes, 1, plane, extent, has_plane, static_img, has_static
    )
    depth[p, v, u] = h[0]
    normals[p, v, u] = wp.vec3(h[1], h[2], h[3])


# --- the static scene, rendered once per frame ---


@wp.func
def within_bound(x: float, y: float, bound: wp.array(dtype=wp.vec3)) -> bool:
    """Whether support-frame point (x, y) [m] satisfies every half-plane a x + b y <= c of `bound`."""
    outside = int(0)
    for i in range(bound.shape[0]):
        b = bound[i]
        if b[0] * x + b[1] * y > b[2]:
            outside = 1
    return outside == 0


@wp.kernel
def render_static(
    mesh: wp.uint64,
    has_mesh: int,
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    bound: wp.array(dtype=wp.vec3),
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    out: wp.array2d(dtype=wp.vec4),
):
    """The static image (H, W): per pixel, (t, normal facing the camera) of the nearest of the
    support plane, where its hit lies within `bound` (support-frame half-planes; none: unbounded),
    and the static parts' `mesh` (camera frame, `has_mesh`); t = NO_HIT where neither is hit."""
    v, u = wp.tid()
    d = pixel_dir(u, v, fx, fy, cx, cy)
    s = support_hit(d, plane, extent, has_plane)
    if s[0] < NO_HIT and bound.shape[0] > 0:
        q = s[0] * d - wp.vec3(plane[0, 3], plane[1, 3], plane[2, 3])
        x = wp.dot(q, wp.vec3(plane[0, 0], plane[1, 0], plane[2, 0]))
        y = wp.dot(q, wp.vec3(plane[0, 1], plane[1, 1], plane[2, 1]))
        if not within_bound(x, y, bound):
            s = wp.vec4(NO_HIT, 0.0, 0.0, 0.0)
    if has_mesh != 0:
        h = wp.mesh_query_ray(mesh, wp.vec3(0.0, 0.0, 0.0), d, s[0])
        if h.result and h.t > 0.0 and h.t < s[0]:
            n = face_camera(h.normal, d)
            s = wp.vec4(h.t, n[0], n[1], n[2])
    out[v, u] = s


@wp.kernel
def static_distance(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
    """Per point (camera frame [m]), its distance [m] to the static parts' `mesh`, or `max_dist`
    where none of it lies nearer."""
    i = wp.tid()
    p = points[i]
    q = wp.mesh_query_point_no_sign(mesh, p, max_dist)
    dist = max_dist
    if q.result:
        dist = wp.min(wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v)), max_dist)
    out[i] = dist
