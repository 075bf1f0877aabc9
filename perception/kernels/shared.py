"""Warp functions shared by the kernel modules beside this one (written once, compiled into each
module that calls them), and the one buffer-clearing kernel of the likelihood's and ICP's hosts.

Conventions: pixel (u, v) has its centre at integer coordinates and its ray direction
((u - cx)/fx, (v - cy)/fy, 1), so a hit's ray parameter t is its depth z [m]. The support plane is
a (4, 4) T_camera_support: columns x axis, y axis, normal (z axis), origin, camera frame.

The static scene of a pixel is either that support plane (cast per ray), or, where the frame knows
its static parts (`has_static`), the frame's static image: (H, W) vec4 (t, normal facing the
camera) rendered once (`kernels.render.render_static`: the support bounded by its observed extent
and the known static parts), t = NO_HIT where nothing static is hit. `static_hit` is the one
place the kernels read it.
"""

import warp as wp

NO_HIT = wp.constant(1.0e10)  # ray parameter meaning "nothing hit yet"


@wp.func
def pixel_dir(u: int, v: int, fx: float, fy: float, cx: float, cy: float) -> wp.vec3:
    return wp.vec3((float(u) - cx) / fx, (float(v) - cy) / fy, 1.0)


@wp.func
def cast_support(d: wp.vec3, plane: wp.mat44, extent: wp.vec2, has_plane: int) -> float:
    """Ray parameter of the support plane (z = 0 of its frame), NO_HIT if missed.

    `plane` columns: x axis, y axis, normal (z axis), origin, all in the camera frame. A negative
    extent means the plane is infinite; otherwise |x| <= extent[0], |y| <= extent[1] is the slab top.
    """
    if has_plane == 0:
        return NO_HIT
    n = wp.vec3(plane[0, 2], plane[1, 2], plane[2, 2])
    o = wp.vec3(plane[0, 3], plane[1, 3], plane[2, 3])
    den = wp.dot(d, n)
    if wp.abs(den) < 1.0e-12:
        return NO_HIT
    t = wp.dot(o, n) / den
    if t <= 0.0:
        return NO_HIT
    if extent[0] >= 0.0:
        q = t * d - o
        ex = wp.vec3(plane[0, 0], plane[1, 0], plane[2, 0])
        ey = wp.vec3(plane[0, 1], plane[1, 1], plane[2, 1])
        if wp.abs(wp.dot(q, ex)) > extent[0] or wp.abs(wp.dot(q, ey)) > extent[1]:
            return NO_HIT
    return t


@wp.func
def face_camera(n: wp.vec3, d: wp.vec3) -> wp.vec3:
    m = wp.normalize(n)
    if wp.dot(m, d) > 0.0:
        return -m
    return m


@wp.func
def support_hit(d: wp.vec3, plane: wp.mat44, extent: wp.vec2, has_plane: int) -> wp.vec4:
    """The support plane's hit of ray direction d: (t, normal facing the camera), t = NO_HIT and a
    zero normal where the ray misses it (or there is no plane)."""
    t = cast_support(d, plane, extent, has_plane)
    n = wp.vec3(0.0, 0.0, 0.0)
    if t < NO_HIT:
        n = face_camera(wp.vec3(plane[0, 2], plane[1, 2], plane[2, 2]), d)
    return wp.vec4(t, n[0], n[1], n[2])


@wp.func
def static_hit(
    u: int,
    v: int,
    d: wp.vec3,
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    static_img: wp.array2d(dtype=wp.vec4),
    has_static: int,
) -> wp.vec4:
    """The static scene's hit of pixel (u, v), ray direction d: (t, normal facing the camera), t =
    NO_HIT where nothing static is hit. The static image where there is one, else `support_hit`."""
    if has_static != 0:
        return static_img[v, u]
    return support_hit(d, plane, extent, has_plane)


@wp.func
def roi_grid(r: wp.vec4i, stride: int):
    """The scoring-grid pixels inside ROI box r = (u0, v0, u1, v1) (u1, v1 exclusive), every
    `stride`-th column and row: (first grid column, first grid row, grid width, grid pixel count)."""
    g0 = (r[0] + stride - 1) / stride
    h0 = (r[1] + stride - 1) / stride
    w = (r[2] + stride - 1) / stride - g0
    return wp.vec4i(g0, h0, w, w * ((r[3] + stride - 1) / stride - h0))


@wp.func
def roi_pixel(grid: wp.vec4i, i: int, stride: int) -> wp.vec2i:
    """Pixel (u, v) of the i-th grid pixel (row-major, 0 <= i < grid[3]) of a `roi_grid`."""
    return wp.vec2i((grid[0] + i % grid[2]) * stride, (grid[1] + i / grid[2]) * stride)


@wp.func
def add_sums(acc: wp.array2d(dtype=wp.float64), p: int, s1: wp.float64, s2: wp.float64):
    """acc[p] += (s1, s2), each by an atomic add, skipped where it is zero (most threads of a ROI walk)."""
    if s1 != wp.float64(0.0):
        wp.atomic_add(acc, p, 0, s1)
    if s2 != wp.float64(0.0):
        wp.atomic_add(acc, p, 1, s2)


@wp.kernel
def fill_uint64(value: wp.uint64, out: wp.array2d(dtype=wp.uint64)):
    i, j = wp.tid()
    out[i, j] = value
