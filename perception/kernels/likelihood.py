"""Warp kernels of the batched likelihood (host: `perception.likelihood.SceneLikelihood`): the
per-pixel terms, the static scene's background, the fused render-and-score over each particle's
region of interest (`score_roi`), its naive reference, and the rasterized variant (front faces
into a per-particle z-buffer, only covered pixels scored). `@wp.kernel`/`@wp.func` only.

Conventions as in `kernels.render`; the ROI walk and the support-plane hit are `kernels.shared`'s.
"""

import warp as wp

from goalscene.perception.kernels.render import cast_scene
from goalscene.perception.kernels.shared import (
    NO_HIT,
    add_sums,
    face_camera,
    pixel_dir,
    roi_grid,
    roi_pixel,
    static_hit,
)

MODE_SEED = wp.constant(0)
MODE_ROBUST = wp.constant(1)


@wp.func
def pixel_terms(
    D: float, N: wp.vec3, hit: wp.vec4, mode: int, inv_tau_d: float, inv_tau_n: float, occlusion: float
) -> wp.vec2:
    """The (depth, normal) terms of one observed pixel (D > 0) against one rendered pixel `hit`.

    seed: ((D - D')^2 [m^2], acos(N . N') [rad]), with D' = 0 and N' = 0 where nothing is rendered.
    robust: (min(((D - D')/tau_d)^2, 1), min(acos(N . N')/tau_n, 1)), and (1, 1) where nothing is
    rendered; (occlusion, occlusion) where the reading lies more than tau_d in front of the
    rendered surface (something unmodelled in front of it); dimensionless, each in [0, 1].
    """
    Nr = wp.vec3(hit[1], hit[2], hit[3])
    c = wp.clamp(wp.dot(N, Nr), -1.0, 1.0)
    if mode == MODE_SEED:
        e = D - hit[0]
        return wp.vec2(e * e, wp.acos(c))
    if hit[0] <= 0.0:
        return wp.vec2(1.0, 1.0)
    e = (D - hit[0]) * inv_tau_d
    if e < -1.0:
        return wp.vec2(occlusion, occlusion)
    return wp.vec2(wp.min(e * e, 1.0), wp.min(wp.acos(c) * inv_tau_n, 1.0))


@wp.kernel
def background_terms(
    obs_depth: wp.array2d(dtype=float),
    obs_normals: wp.array2d(dtype=wp.vec3),
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    mode: int,
    inv_tau_d: float,
    inv_tau_n: float,
    occlusion: float,
    stride: int,
    terms: wp.array2d(dtype=wp.vec2),
):
    """Per pixel, the terms of the static scene alone (`static_hit`, no object): every pixel that no
    object covers scores this, the same for all particles, so it is summed once per observation.
    Only the pixels on the scoring grid (u and v multiples of `stride`) count."""
    v, u = wp.tid()
    D = obs_depth[v, u]
    if D <= 0.0 or u % stride != 0 or v % stride != 0:
        terms[v, u] = wp.vec2(0.0, 0.0)
        return
    d = pixel_dir(u, v, fx, fy, cx, cy)
    s = static_hit(u, v, d, plane, extent, has_plane, static_img, has_static)
    h = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if s[0] < NO_HIT:
        h = s
    terms[v, u] = pixel_terms(D, obs_normals[v, u], h, mode, inv_tau_d, inv_tau_n, occlusion)


@wp.kernel
def score_roi(
    mesh_ids: wp.array(dtype=wp.uint64),
    R_object_camera: wp.array2d(dtype=wp.mat33),
    origin_object: wp.array2d(dtype=wp.vec3),
    boxes: wp.array2d(dtype=wp.vec4i),
    roi: wp.array(dtype=wp.vec4i),
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    obs_depth: wp.array2d(dtype=float),
    obs_normals: wp.array2d(dtype=wp.vec3),
    background: wp.array2d(dtype=wp.vec2),
    mode: int,
    inv_tau_d: float,
    inv_tau_n: float,
    occlusion: float,
    stride: int,
    threads: int,
    acc: wp.array2d(dtype=wp.float64),
):
    """Fused render-and-score over each particle's region of interest, no image written.

    Thread (p, j) walks the observed grid pixels j, j + threads, ... of particle p's ROI box
    (every `stride`-th column and row; stride 1 = every pixel) and adds
    (terms - background terms): outside the box the particle renders the static scene only, so
    the full sum is the background total (host side) plus this correction."""
    p, j = wp.tid()
    grid = roi_grid(roi[p], stride)
    s1 = wp.float64(0.0)  # float64: the sum is a small correction to a large background total
    s2 = wp.float64(0.0)
    i = int(j)
    while i < grid[3]:
        px = roi_pixel(grid, i, stride)
        u = px[0]
        v = px[1]
        D = obs_depth[v, u]
        if D > 0.0:
            d = pixel_dir(u, v, fx, fy, cx, cy)
            h = cast_scene(
                p,
                u,
                v,
                d,
                mesh_ids,
                R_object_camera,
                origin_object,
                boxes,
                1,
                plane,
                extent,
                has_plane,
                static_img,
                has_static,
            )
            e = pixel_terms(D, obs_normals[v, u], h, mode, inv_tau_d, inv_tau_n, occlusion)
            b = background[v, u]
            s1 += wp.float64(e[0]) - wp.float64(b[0])
            s2 += wp.float64(e[1]) - wp.float64(b[1])
        i += threads
    add_sums(acc, p, s1, s2)


@wp.kernel
def score_naive(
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
    obs_depth: wp.array2d(dtype=float),
    obs_normals: wp.array2d(dtype=wp.vec3),
    mode: int,
    inv_tau_d: float,
    inv_tau_n: float,
    occlusion: float,
    stride: int,
    acc: wp.array2d(dtype=wp.float64),
):
    """The naive reference: one thread per (particle, pixel), every pixel cast against every object's
    BVH and the support, its full terms added to the particle's sums with atomics. Launched over
    the scoring grid: thread (p, gv, gu) is pixel (gu * stride, gv * stride)."""
    p, gv, gu = wp.tid()
    u = gu * stride
    v = gv * stride
    d = pixel_dir(u, v, fx, fy, cx, cy)
    h = cast_scene(
        p, u, v, d, mesh_ids, R_object_camera, origin_object, boxes, 0, plane, extent, has_plane, static_img, has_static
    )
    D = obs_depth[v, u]
    if D > 0.0:
        e = pixel_terms(D, obs_normals[v, u], h, mode, inv_tau_d, inv_tau_n, occlusion)
        wp.atomic_add(acc, p, 0, wp.float64(e[0]))
        wp.atomic_add(acc, p, 1, wp.float64(e[1]))


# --- rasterized variant: front faces into a per-particle z-buffer, only covered pixels scored ---

ZBUF_EMPTY = wp.constant(wp.uint64(0xFFFFFFFFFFFFFFFF))
DEPTH_QUANTUM = wp.constant(1.0e7)  # z-buffer key resolution: 1e-7 m (keys order faces by depth)


@wp.kernel
def raster_front_faces(
    T_camera_objects: wp.array2d(dtype=wp.mat44),
    points: wp.array(dtype=wp.vec3),
    tris: wp.array(dtype=wp.vec3i),
    tri_slot: wp.array(dtype=int),
    cull: wp.array(dtype=int),
    boxes: wp.array2d(dtype=wp.vec4i),
    obs_depth: wp.array2d(dtype=float),
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    stride: int,
    zbuf: wp.array2d(dtype=wp.uint64),
):
    """Thread (p, f): triangle f of particle p into the z-buffer (64-bit atomic min of depth | face),

    - dropped when it faces away from the camera and its object is closed (`cull[k]` = +1 for
      outward faces, -1 for inward ones, 0 = never cull): the nearest surface of a closed object
      seen from outside is always a front face;
    - written only at grid pixels inside its object's pixel box that hold an observed depth (D > 0):
      exactly the pixels `score_zbuffer` reads, and resets, so the buffer needs no clearing pass.
    """
    p, f = wp.tid()
    k = tri_slot[f]
    T = T_camera_objects[p, k]
    tri = tris[f]
    a = wp.transform_point(T, points[tri[0]])
    b = wp.transform_point(T, points[tri[1]])
    c = wp.transform_point(T, points[tri[2]])
    if a[2] <= 1.0e-3 or b[2] <= 1.0e-3 or c[2] <= 1.0e-3:
        return
    side = cull[k]
    if side != 0:
        if float(side) * wp.dot(wp.cross(b - a, c - a), a) >= 0.0:
            return
    ax = fx * a[0] / a[2] + cx
    ay = fy * a[1] / a[2] + cy
    bx = fx * b[0] / b[2] + cx
    by = fy * b[1] / b[2] + cy
    qx = fx * c[0] / c[2] + cx
    qy = fy * c[1] / c[2] + cy
    box = boxes[p, k]
    u0 = wp.max(int(wp.ceil(wp.min(ax, wp.min(bx, qx)))), box[0])
    u1 = wp.min(int(wp.floor(wp.max(ax, wp.max(bx, qx)))), box[2] - 1)
    v0 = wp.max(int(wp.ceil(wp.min(ay, wp.min(by, qy)))), box[1])
    v1 = wp.min(int(wp.floor(wp.max(ay, wp.max(by, qy)))), box[3] - 1)
    if u0 > u1 or v0 > v1:
        return
    area = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
    if wp.abs(area) < 1.0e-12:
        return
    u0 = ((u0 + stride - 1) / stride) * stride
    v0 = ((v0 + stride - 1) / stride) * stride
    inv = 1.0 / area
    iza = 1.0 / a[2]
    izb = 1.0 / b[2]
    izc = 1.0 / c[2]
    v = int(v0)
    while v <= v1:
        u = int(u0)
        while u <= u1:
            px = float(u)
            py = float(v)
            w0 = ((bx - px) * (qy - py) - (by - py) * (qx - px)) * inv
            w1 = ((qx - px) * (ay - py) - (qy - py) * (ax - px)) * inv
            w2 = 1.0 - w0 - w1
            if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                if obs_depth[v, u] > 0.0:
                    z = 1.0 / (w0 * iza + w1 * izb + w2 * izc)
                    key = (wp.uint64(z * DEPTH_QUANTUM) << wp.uint64(32)) | wp.uint64(f)
                    wp.atomic_min(zbuf, p, v * width + u, key)
            u += stride
        v += stride


@wp.kernel
def score_zbuffer(
    T_camera_objects: wp.array2d(dtype=wp.mat44),
    face_planes: wp.array(dtype=wp.vec4),
    tri_slot: wp.array(dtype=int),
    roi: wp.array(dtype=wp.vec4i),
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    obs_depth: wp.array2d(dtype=float),
    obs_normals: wp.array2d(dtype=wp.vec3),
    background: wp.array2d(dtype=wp.vec2),
    mode: int,
    inv_tau_d: float,
    inv_tau_n: float,
    occlusion: float,
    stride: int,
    threads: int,
    zbuf: wp.array2d(dtype=wp.uint64),
    acc: wp.array2d(dtype=wp.float64),
):
    """Score particle p's covered ROI grid pixels from its z-buffer and reset them to empty.

    A pixel no face covers renders the static scene alone, whose terms the background already
    holds: its correction is 0 and it costs one read. A covered one gets the nearest face's exact
    depth by ray-plane intersection with `face_planes[f]` = (unit normal, offset) in the model
    frame (n . x = w), compared with the support's."""
    p, j = wp.tid()
    grid = roi_grid(roi[p], stride)
    s1 = wp.float64(0.0)
    s2 = wp.float64(0.0)
    i = int(j)
    while i < grid[3]:
        px = roi_pixel(grid, i, stride)
        u = px[0]
        v = px[1]
        D = obs_depth[v, u]
        if D > 0.0:
            idx = v * width + u
            key = zbuf[p, idx]
            if key != ZBUF_EMPTY:
                zbuf[p, idx] = ZBUF_EMPTY
                f = int(key & wp.uint64(0xFFFFFFFF))
                fp = face_planes[f]
                T = T_camera_objects[p, tri_slot[f]]
                nc = wp.transform_vector(T, wp.vec3(fp[0], fp[1], fp[2]))
                d = pixel_dir(u, v, fx, fy, cx, cy)
                sup = static_hit(u, v, d, plane, extent, has_plane, static_img, has_static)
                best = sup[0]
                nrm = wp.vec3(sup[1], sup[2], sup[3])
                den = wp.dot(d, nc)
                if den != 0.0:
                    t = (fp[3] + wp.dot(nc, wp.vec3(T[0, 3], T[1, 3], T[2, 3]))) / den
                    if t > 0.0 and t < best:
                        best = t
                        nrm = face_camera(nc, d)
                h = wp.vec4(0.0, 0.0, 0.0, 0.0)
                if best < NO_HIT:
                    h = wp.vec4(best, nrm[0], nrm[1], nrm[2])
                e = pixel_terms(D, obs_normals[v, u], h, mode, inv_tau_d, inv_tau_n, occlusion)
                b = background[v, u]
                s1 += wp.float64(e[0]) - wp.float64(b[0])
                s2 += wp.float64(e[1]) - wp.float64(b[1])
        i += threads
    add_sums(acc, p, s1, s2)
