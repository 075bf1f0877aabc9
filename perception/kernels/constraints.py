"""The Warp kernel of the particle filter's physical constraints (host:
`perception.filter.constraints.ConstraintKernel`) and its parts, and the exact signed-distance grid
of a mesh (`grid_signed_distance`, for `perception.filter.shapes.ShapePrior`). `@wp.kernel`/`@wp.func`
only."""

import warp as wp


@wp.func
def out_of_sight(
    Ra: wp.mat33,
    ta: wp.vec3,
    probe: wp.array(dtype=wp.vec3),
    probe_normal: wp.array(dtype=wp.vec3),
    start: int,
    end: int,
    depth: wp.array2d(dtype=float),
    far_depth: wp.array2d(dtype=float),
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    min_visible: float,
    min_observed: float,
) -> float:
    """1 if the object posed (Ra, ta) has its centre projecting out of the image, fewer than
    `min_observed` of its camera-facing probe points (probe[start:end], model frame) that land in the
    image land on a depth reading at most 5 cm behind them (the sensor neither returned nothing
    there nor saw past the object), or fewer than `min_visible` of those on a reading escape hiding
    behind the observed surface (`far_depth`, the farthest reading of each pixel's 3 x 3
    neighbourhood, more than 1.5 cm in front of them); else 0."""
    height = depth.shape[0]
    width = depth.shape[1]
    worst = float(0.0)
    z = wp.max(ta[2], 1.0e-6)
    u = fx * ta[0] / z + cx
    v = fy * ta[1] / z + cy
    if ta[2] <= 0.0 or u < 0.0 or u > float(width) or v < 0.0 or v > float(height):
        worst = 1.0
    in_view = int(0)
    borne = int(0)
    counted = int(0)
    seen = int(0)
    for i in range(start, end):
        x = Ra * probe[i] + ta
        n = Ra * probe_normal[i]
        if wp.dot(n, x) < 0.0 and x[2] > 0.0:
            ui = int(wp.round(fx * x[0] / x[2] + cx))
            vi = int(wp.round(fy * x[1] / x[2] + cy))
            if ui >= 0 and ui < width and vi >= 0 and vi < height:
                in_view += 1
                d = depth[vi, ui]
                if d > 0.0:
                    counted += 1
                    if d < x[2] + 0.05:
                        borne += 1
                    if far_depth[vi, ui] > x[2] - 0.015:
                        seen += 1
    if float(seen) / float(wp.max(counted, 1)) < min_visible or float(borne) < min_observed * float(in_view):
        worst = wp.max(worst, 1.0)
    return worst


@wp.func
def sinking(
    Ra: wp.mat33, ta: wp.vec3, hull: wp.array(dtype=wp.vec3), start: int, end: int, plane_n: wp.vec3, plane_d: float
) -> float:
    """How deep [m] the lowest of the hull points hull[start:end] (model frame) of the object posed
    (Ra, ta) lies below the plane n . x + d = 0 (negative: the height of the lowest above it)."""
    low = float(1.0e30)
    for i in range(start, end):
        low = wp.min(low, wp.dot(Ra * hull[i] + ta, plane_n) + plane_d)
    return -low


@wp.func
def sdf_bound(
    x: wp.vec3,
    reach: float,
    sdf: wp.array(dtype=float),
    base: int,
    sh: wp.vec3i,
    org: wp.vec3,
    pitch: float,
    radius: float,
) -> float:
    """An upper bound [m] on the signed distance (< 0 inside) of model-frame point x to an object
    whose exact signed distances at the nodes of a grid are sdf[base:] (flat, C order, shape `sh`,
    node (0, 0, 0) at `org`, spacing `pitch` [m]): the least over the 8 nodes c of x's cell of
    sdf(c) + |x - c| (a signed distance is 1-Lipschitz), so a depth read from it is never deeper
    than the true one; for a point whose cell's first node lies more than 2 pitches outside (so do
    the others, by more than 2 - sqrt(3): the point is outside), that node's bound alone (one read,
    not eight). Beyond the grid (which reaches 2 pitches past the mesh's bounds), a point is at
    least 2 pitches + its excess e over the grid away: where `reach` (how deep the caller's probe
    lies in its own object) is no more, the bound only has to be at least `reach`, and |x| +
    `radius` (the farthest vertex from the origin) is, with no read; else the nearest cell's first
    node's bound."""
    g = (x - org) / pitch
    ix = int(wp.floor(g[0]))
    iy = int(wp.floor(g[1]))
    iz = int(wp.floor(g[2]))
    kx = wp.clamp(ix, 0, sh[0] - 2)
    ky = wp.clamp(iy, 0, sh[1] - 2)
    kz = wp.clamp(iz, 0, sh[2] - 2)
    beyond = kx != ix or ky != iy or kz != iz
    if beyond:
        e = wp.max(
            wp.max(-g[0], g[0] - float(sh[0] - 1)),
            wp.max(wp.max(-g[1], g[1] - float(sh[1] - 1)), wp.max(-g[2], g[2] - float(sh[2] - 1))),
        )
        if reach <= pitch * (2.0 + wp.max(e, 0.0)):
            return wp.length(x) + radius
    first = sdf[base + (kx * sh[1] + ky) * sh[2] + kz]
    best = first + wp.length(x - (org + pitch * wp.vec3(float(kx), float(ky), float(kz))))
    if beyond or first > 2.0 * pitch:
        return best
    for c in range(1, 8):
        jx = ix + c / 4
        jy = iy + (c / 2) % 2
        jz = iz + c % 2
        node = org + pitch * wp.vec3(float(jx), float(jy), float(jz))
        best = wp.min(best, sdf[base + (jx * sh[1] + jy) * sh[2] + jz] + wp.length(x - node))
    return best


@wp.func
def deepest_solid(
    Ra: wp.mat33,
    ta: wp.vec3,
    Rb: wp.mat33,
    tb: wp.vec3,
    solid: wp.array(dtype=wp.vec3),
    solid_depth: wp.array(dtype=float),
    start: int,
    end: int,
    sdf: wp.array(dtype=float),
    base: int,
    sh: wp.vec3i,
    org: wp.vec3,
    pitch: float,
    radius: float,
) -> float:
    """The least `sdf_bound` minus own depth [m] of object b's solid probes solid[start:end]
    (model frame, posed (Rb, tb); depths solid_depth[start:end] inside b) in object a's
    signed-distance grid (posed (Ra, ta); a's bounding `radius`): minus a lower bound on the
    translation that separates the two (a probe at depth r_b in b and r_a in a centres two
    overlapping balls, one in each)."""
    RaT = wp.transpose(Ra)
    R = RaT * Rb
    t = RaT * (tb - ta)
    deepest = float(1.0e30)
    for i in range(start, end):
        deepest = wp.min(
            deepest, sdf_bound(R * solid[i] + t, solid_depth[i], sdf, base, sh, org, pitch, radius) - solid_depth[i]
        )
    return deepest


@wp.func
def solid_distance(kind: int, size: wp.vec3, q: wp.vec3) -> float:
    """The exact signed distance [m] (< 0 inside) of point q (the primitive's frame) to a static
    primitive (`perception.filter.shapes.StaticSolids`): kind 0 a box of half extents `size`, 1 a
    solid of revolution about z of section |rho - size[0]| <= size[1], |z| <= size[2], 2 a ball of
    radius size[0]."""
    if kind == 2:
        return wp.length(q) - size[0]
    e = wp.vec3(wp.abs(q[0]) - size[0], wp.abs(q[1]) - size[1], wp.abs(q[2]) - size[2])
    if kind == 1:
        rho = wp.sqrt(q[0] * q[0] + q[1] * q[1])
        e = wp.vec3(wp.abs(rho - size[0]) - size[1], wp.abs(q[2]) - size[2], -1.0e30)
    outside = wp.length(wp.vec3(wp.max(e[0], 0.0), wp.max(e[1], 0.0), wp.max(e[2], 0.0)))
    return outside + wp.min(wp.max(e[0], wp.max(e[1], e[2])), 0.0)


@wp.func
def static_depth(
    Ra: wp.mat33,
    ta: wp.vec3,
    radius: float,
    solid: wp.array(dtype=wp.vec3),
    solid_depth: wp.array(dtype=float),
    start: int,
    end: int,
    n_static: int,
    part_R: wp.array(dtype=wp.mat33),
    part_t: wp.array(dtype=wp.vec3),
    part_kind: wp.array(dtype=wp.int32),
    part_size: wp.array(dtype=wp.vec3),
) -> float:
    """The deepest [m] (0 if none) that the object posed (Ra, ta) (bounding radius `radius` about
    its origin; solid probes solid[start:end], depths solid_depth[start:end]) reaches into any of
    the first `n_static` static primitives (camera -> primitive: q = part_R x + part_t): the
    greatest own depth minus `solid_distance`, a lower bound on the translation that frees it.
    A primitive farther than `radius` from the object's origin is skipped (no probe can reach it)."""
    deepest = float(0.0)
    for s in range(n_static):
        R = part_R[s] * Ra
        t = part_R[s] * ta + part_t[s]
        kind = part_kind[s]
        size = part_size[s]
        if solid_distance(kind, size, t) < radius:
            for i in range(start, end):
                deepest = wp.max(deepest, solid_depth[i] - solid_distance(kind, size, R * solid[i] + t))
    return deepest


@wp.kernel
def grid_signed_distance(
    mesh: wp.uint64, org: wp.vec3, pitch: float, sh: wp.vec3i, max_dist: float, out: wp.array(dtype=float)
):
    """The exact signed distance [m] (< 0 inside, by the winding number) of each node of the grid
    (shape `sh`, node (0, 0, 0) at `org`, spacing `pitch` [m]) to `mesh` (model frame); out flat,
    C order; `max_dist` where the mesh is farther."""
    i = wp.tid()
    ix = i / (sh[1] * sh[2])
    iy = (i / sh[2]) % sh[1]
    iz = i % sh[2]
    x = org + pitch * wp.vec3(float(ix), float(iy), float(iz))
    q = wp.mesh_query_point_sign_winding_number(mesh, x, max_dist, 2.0, 0.5)
    d = max_dist
    if q.result:
        d = q.sign * wp.length(x - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
    out[i] = d


@wp.kernel
def scene_violation(
    R: wp.array2d(dtype=wp.mat33),
    t: wp.array2d(dtype=wp.vec3),
    active: wp.array2d(dtype=wp.int32),
    radius: wp.array(dtype=float),
    hull: wp.array(dtype=wp.vec3),
    hull_start: wp.array(dtype=wp.int32),
    probe: wp.array(dtype=wp.vec3),
    probe_normal: wp.array(dtype=wp.vec3),
    probe_start: wp.array(dtype=wp.int32),
    solid: wp.array(dtype=wp.vec3),
    solid_depth: wp.array(dtype=float),
    solid_start: wp.array(dtype=wp.int32),
    pair_end: wp.array(dtype=wp.int32),
    sdf: wp.array(dtype=float),
    sdf_start: wp.array(dtype=wp.int32),
    sdf_shape: wp.array(dtype=wp.vec3i),
    sdf_origin: wp.array(dtype=wp.vec3),
    sdf_pitch: wp.array(dtype=float),
    depth: wp.array2d(dtype=float),
    far_depth: wp.array2d(dtype=float),
    n_static: int,
    part_R: wp.array(dtype=wp.mat33),
    part_t: wp.array(dtype=wp.vec3),
    part_kind: wp.array(dtype=wp.int32),
    part_size: wp.array(dtype=wp.vec3),
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    plane_n: wp.vec3,
    plane_d: float,
    min_visible: float,
    min_observed: float,
    table_tolerance: float,
    penetration: float,
    out: wp.array2d(dtype=float),
):
    """Per (particle p, object a), the worst violation [m] of object a in scene p beyond the
    tolerances (0 if none, or if a is not active in p; active (P, K)): 1 if its centre projects out
    of the image, less than `min_observed` of its camera-facing probe points in the image land on a
    reading at most 5 cm behind them, or less than `min_visible` of those on a reading escape
    hiding behind the observed `depth` (H, W) [m] (more than 1.5 cm in front: `out_of_sight`); else the deepest sinking of its
    hull points into the plane (n . x + d = 0) beyond `table_tolerance` [m], of its solid probes
    into the `n_static` static primitives (`static_depth`) beyond `penetration` [m], or of another
    active object b's solid probes solid[solid_start[b]:pair_end[b]] (its surface probes alone, or
    with its interior ones) into a's signed-distance grid (`deepest_solid`, flat, C order) beyond
    `penetration` [m].
    R, t (P, K): T_camera_object rotations and translations. One thread per entry: no atomics."""
    p, a = wp.tid()
    if active[p, a] == 0:
        out[p, a] = 0.0
        return
    Ra = R[p, a]
    ta = t[p, a]
    worst = out_of_sight(
        Ra,
        ta,
        probe,
        probe_normal,
        probe_start[a],
        probe_start[a + 1],
        depth,
        far_depth,
        fx,
        fy,
        cx,
        cy,
        min_visible,
        min_observed,
    )
    sink = sinking(Ra, ta, hull, hull_start[a], hull_start[a + 1], plane_n, plane_d)
    worst = wp.max(worst, wp.max(sink - table_tolerance, 0.0))
    fixed = static_depth(
        Ra,
        ta,
        radius[a],
        solid,
        solid_depth,
        solid_start[a],
        solid_start[a + 1],
        n_static,
        part_R,
        part_t,
        part_kind,
        part_size,
    )
    worst = wp.max(worst, fixed - penetration)
    for b in range(active.shape[1]):
        if b != a and active[p, b] != 0:
            tb = t[p, b]
            if wp.length(ta - tb) < radius[a] + radius[b]:
                deepest = deepest_solid(
                    Ra,
                    ta,
                    R[p, b],
                    tb,
                    solid,
                    solid_depth,
                    solid_start[b],
                    pair_end[b],
                    sdf,
                    sdf_start[a],
                    sdf_shape[a],
                    sdf_origin[a],
                    sdf_pitch[a],
                    radius[a],
                )
                worst = wp.max(worst, -deepest - penetration)
    out[p, a] = worst
