"""Piecewise-constant-curvature (PCC) kinematics of a planar soft arm (numpy only).

The paper's curvature algorithm (Alg. 1), forward kinematics (Alg. 2, Eqs. 6-8),
closed-form Jacobian (Eq. 9) and iterative inverse kinematics (Alg. 3).

Conventions: an arm of ``n`` segments with curvatures ``k`` (1/m, signed, right
hand rule about +z) and lengths ``lengths`` (m) starts at ``base`` (default the
origin) with tangent angle ``theta0`` (rad). A *pose* is ``(x, y, theta)``: the
position of a backbone point and the tangent angle there. A *point* on the arm
is a pair ``(segment, s)`` with ``0 <= s <= lengths[segment]``.

Every function broadcasts over leading batch dimensions of ``k``. The straight
limit ``k -> 0`` is handled by Taylor series of the arc functions below, so
there is no division by (near) zero and derivatives stay smooth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

IKMethod = Literal["transpose", "dls"]
"""The paper's Jacobian transpose (Alg. 3) or damped least squares."""

__all__ = [
    "IKMethod",
    "wrap_angle",
    "arc_functions",
    "boundary_poses",
    "point_poses",
    "marker_positions",
    "backbone",
    "jacobian",
    "curvature_from_arc",
    "curvatures_from_markers",
    "IKResult",
    "solve_ik",
    "solve_ik_batch",
    "end_effector",
]

Array = NDArray[np.float64]

# Below this |u| the closed forms lose digits to cancellation; the series
# (4 terms, truncation error < 1e-17 here) are used instead.
_SERIES_BELOW = 2e-2


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles to (-pi, pi]."""
    wrapped = np.pi - np.remainder(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)
    return wrapped


def _wrap_scalar(angle: float) -> float:
    """:func:`wrap_angle` for one Python float (the same floor-mod; no array overhead in per-step code)."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def _sin_cos_integrals(u: Array) -> tuple[Array, Array]:
    """``S(u) = sin(u)/u`` and ``C(u) = (1 - cos u)/u`` (see :func:`arc_functions`)."""
    small = np.abs(u) < _SERIES_BELOW
    if not small.any():
        return np.sin(u) / u, (1.0 - np.cos(u)) / u
    us = np.where(small, 1.0, u)  # a safe denominator; the series covers the rest
    u2 = u * u
    S = np.where(small, 1.0 - u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0)), np.sin(us) / us)
    C = np.where(small, u / 2.0 * (1.0 - u2 / 12.0 * (1.0 - u2 / 30.0 * (1.0 - u2 / 56.0))), (1.0 - np.cos(us)) / us)
    return S, C


def _moment_integrals(u: Array) -> tuple[Array, Array]:
    """``A(u) = (cos u + u sin u - 1)/u^2`` and ``B(u) = (sin u - u cos u)/u^2`` (see :func:`arc_functions`)."""
    small = np.abs(u) < _SERIES_BELOW
    us = np.where(small, 1.0, u)
    u2 = u * u
    cos, sin = np.cos(us), np.sin(us)
    with np.errstate(invalid="ignore"):
        A_closed = (cos + us * sin - 1.0) / (us * us)
        B_closed = (sin - us * cos) / (us * us)
    A = np.where(small, 0.5 - u2 / 8.0 * (1.0 - u2 / 18.0 * (1.0 - u2 / 40.0)), A_closed)
    B = np.where(small, u / 3.0 * (1.0 - u2 / 10.0 * (1.0 - u2 / 28.0 * (1.0 - u2 / 54.0))), B_closed)
    return A, B


def arc_functions(u: ArrayLike) -> tuple[Array, Array, Array, Array]:
    """The four integrals that PCC kinematics is built from, at ``u = k s``.

    ``S(u) = sin(u)/u = int_0^1 cos(u v) dv``,
    ``C(u) = (1 - cos u)/u = int_0^1 sin(u v) dv``,
    ``A(u) = int_0^1 v cos(u v) dv = (cos u + u sin u - 1)/u^2 = dC/du``,
    ``B(u) = int_0^1 v sin(u v) dv = (sin u - u cos u)/u^2 = -dS/du``.
    Below ``|u| = 0.02`` their Taylor series (truncation error < 1e-17) replace
    the closed forms, which lose digits to cancellation there.
    """
    u = np.asarray(u, dtype=float)
    return (*_sin_cos_integrals(u), *_moment_integrals(u))


def _as_lengths(lengths: ArrayLike, n: int) -> Array:
    lengths = np.asarray(lengths, dtype=float)
    lengths = np.full(n, float(lengths)) if lengths.ndim == 0 else np.broadcast_to(lengths, (n,))
    if not (np.isfinite(lengths).all() and (lengths > 0).all()):
        raise ValueError(f"segment lengths must be positive and finite, got {lengths}")
    return lengths


def _arc_offset(theta_start: Array, k: Array, s: Array) -> tuple[Array, Array]:
    """Displacement (dx, dy) along an arc of curvature k, length s, start angle theta_start."""
    S, C = _sin_cos_integrals(k * s)
    c0, s0 = np.cos(theta_start), np.sin(theta_start)
    return s * (c0 * S - s0 * C), s * (s0 * S + c0 * C)


def boundary_poses(k: ArrayLike, lengths: ArrayLike, theta0: float = np.pi / 2, base: ArrayLike = (0.0, 0.0)) -> Array:
    """Poses at the n+1 segment boundaries (base, segment ends), shape ``(..., n+1, 3)``.

    This is Alg. 2 evaluated at ``s = L_i`` for every segment, chained from the
    grounded base: ``theta_i(0) = theta_{i-1}(L_{i-1})`` (Eq. 6) and Eqs. 7-8.
    """
    k = np.asarray(k, dtype=float)
    return _boundary(k, _as_lengths(lengths, k.shape[-1]), theta0, np.asarray(base, dtype=float))


def _boundary(k: Array, lengths: Array, theta0: float, base: Array) -> Array:
    """:func:`boundary_poses` of checked arguments."""
    n = k.shape[-1]
    theta_end = theta0 + np.cumsum(k * lengths, axis=-1)
    theta_start = np.concatenate([np.full((*k.shape[:-1], 1), theta0), theta_end[..., :-1]], axis=-1)
    dx, dy = _arc_offset(theta_start, k, lengths)
    poses = np.empty((*k.shape[:-1], n + 1, 3))
    poses[..., 0, 0] = base[..., 0]
    poses[..., 0, 1] = base[..., 1]
    poses[..., 0, 2] = theta0
    poses[..., 1:, 0] = base[..., 0, None] + np.cumsum(dx, axis=-1)
    poses[..., 1:, 1] = base[..., 1, None] + np.cumsum(dy, axis=-1)
    poses[..., 1:, 2] = theta_end
    return poses


def _check_points(points: ArrayLike, lengths: Array) -> tuple[NDArray[np.intp], Array]:
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.ndim != 2 or pts.shape[-1] != 2:
        raise ValueError(f"points must be (segment, s) pairs of shape (P, 2), got shape {pts.shape}")
    seg = pts[:, 0].astype(np.intp)
    if not ((seg == pts[:, 0]).all() and (seg >= 0).all() and (seg < lengths.shape[0]).all()):
        raise ValueError(f"point segment indices must be integers in 0..{lengths.shape[0] - 1}, got {pts[:, 0]}")
    s = pts[:, 1]
    if not ((s >= 0).all() and (s <= lengths[seg] * (1 + 1e-12)).all()):
        raise ValueError("point arc positions s must lie in [0, L_segment]")
    return seg, s


def end_effector(n_segments: int, segment_length: float) -> Array:
    """The ``points`` array for the arm tip: segment n-1 at s = L."""
    return np.array([[n_segments - 1, segment_length]], dtype=float)


def point_poses(
    k: ArrayLike,
    lengths: ArrayLike,
    points: ArrayLike,
    theta0: float = np.pi / 2,
    base: ArrayLike = (0.0, 0.0),
) -> Array:
    """Poses of arbitrary points ``(segment, s)`` along the arm, shape ``(..., P, 3)`` (Alg. 2)."""
    k = np.asarray(k, dtype=float)
    lengths = _as_lengths(lengths, k.shape[-1])
    seg, s = _check_points(points, lengths)
    return _points(_boundary(k, lengths, theta0, np.asarray(base, dtype=float)), k, seg, s)


def _points(bounds: Array, k: Array, seg: NDArray[np.intp], s: Array) -> Array:
    """:func:`point_poses` from the arm's boundary poses ``bounds`` (:func:`_boundary`)."""
    start = bounds[..., seg, :]
    k_seg = k[..., seg]
    dx, dy = _arc_offset(start[..., 2], k_seg, s)
    return np.stack([start[..., 0] + dx, start[..., 1] + dy, start[..., 2] + k_seg * s], axis=-1)


def marker_positions(
    k: ArrayLike, lengths: ArrayLike, theta0: float = np.pi / 2, base: ArrayLike = (0.0, 0.0)
) -> Array:
    """Positions of the n+1 markers (base and segment ends), shape ``(..., n+1, 2)``."""
    return boundary_poses(k, lengths, theta0, base)[..., :2]


def backbone(k: ArrayLike, lengths: ArrayLike, theta0: float = np.pi / 2, samples_per_segment: int = 16) -> Array:
    """Densely sampled backbone positions, shape ``(..., n*samples+1, 2)``, for drawing."""
    k = np.asarray(k, dtype=float)
    n = k.shape[-1]
    lengths = _as_lengths(lengths, n)
    frac = np.arange(samples_per_segment) / samples_per_segment
    points = [(i, f * lengths[i]) for i in range(n) for f in frac] + [(n - 1, lengths[-1])]
    return point_poses(k, lengths, np.array(points), theta0)[..., :2]


def jacobian(k: ArrayLike, lengths: ArrayLike, points: ArrayLike, theta0: float = np.pi / 2) -> Array:
    """Closed-form Jacobian (Eq. 9) of point poses w.r.t. curvatures, shape ``(..., P, 3, n)``.

    A change dk_j bends segment j at every arc position tau by dk_j * tau, which
    rotates the arm beyond tau about p(tau). Integrating that over the segment:
    for a point on segment j at local s, dp/dk_j = R90 int_0^s tau t(tau) dtau;
    for a point beyond segment j, dp/dk_j = R90 [int_0^L tau t(tau) dtau + L (p - p_j_end)],
    with t the unit tangent and R90 the rotation by +90 deg. The integral is
    ``s^2 (cos th0 A - sin th0 B, sin th0 A + cos th0 B)`` at u = k s.
    d theta / dk_j is s on the point's own segment, L_j before it, 0 after.
    """
    k = np.asarray(k, dtype=float)
    lengths = _as_lengths(lengths, k.shape[-1])
    seg, s = _check_points(points, lengths)
    bounds = _boundary(k, lengths, theta0, np.zeros(2))
    return _jacobian(k, lengths, seg, s, bounds, _points(bounds, k, seg, s))


def _jacobian(k: Array, lengths: Array, seg: NDArray[np.intp], s: Array, bounds: Array, pose: Array) -> Array:
    """:func:`jacobian` of checked arguments, from the arm's boundary poses and the points' poses."""
    n = k.shape[-1]
    P = seg.shape[0]

    # Arc-weighted tangent integral over whole segments j: (..., n, 2).
    A, B = _moment_integrals(k * lengths)
    th = bounds[..., :-1, 2]
    c0, s0 = np.cos(th), np.sin(th)
    full = (lengths**2)[:, None] * np.stack([c0 * A - s0 * B, s0 * A + c0 * B], axis=-1)

    # The same integral over the partial segment up to each point: (..., P, 2).
    k_seg = k[..., seg]
    Ap, Bp = _moment_integrals(k_seg * s)
    thp = bounds[..., seg, 2]
    cp, sp = np.cos(thp), np.sin(thp)
    partial = (s**2)[:, None] * np.stack([cp * Ap - sp * Bp, sp * Ap + cp * Bp], axis=-1)

    J = np.zeros((*k.shape[:-1], P, 3, n))
    j_idx = np.arange(n)
    before = j_idx[None, :] < seg[:, None]  # (P, n)
    # Position terms: integral + L_j (p - p_j_end) for segments before the point.
    lever = pose[..., :, None, :2] - bounds[..., None, 1:, :2]  # (..., P, n, 2)
    integral = full[..., None, :, :] + lengths[:, None] * lever  # (..., P, n, 2)
    integral = np.where(before[..., None], integral, 0.0)
    own = np.zeros((*k.shape[:-1], P, n, 2))
    own[..., np.arange(P), seg, :] = partial
    d = integral + own
    J[..., 0, :] = -d[..., 1]  # R90 (a, b) = (-b, a)
    J[..., 1, :] = d[..., 0]
    J[..., 2, :] = np.where(before, lengths, 0.0)
    J[..., np.arange(P), 2, seg] = s
    return J


def curvature_from_arc(start: ArrayLike, end: ArrayLike, theta_start: ArrayLike) -> tuple[Array, Array, Array]:
    """The paper's curvature algorithm (Alg. 1) in closed form.

    Given a segment's start point A, end point B (``(..., 2)``) and the start
    tangent angle, the circular arc through A and B tangent to the start
    direction has signed curvature ``k = 2 sin(phi) / |AB|`` and length
    ``|AB| phi / sin(phi)``, where phi is the angle from the tangent to the
    chord AB; its end tangent is ``theta_start + 2 phi`` (= theta_start + k L).
    This is the construction of Alg. 1 (the centre O is where the normal at A
    meets the bisector of AB) without intersecting lines, and it stays well
    defined for a straight segment (phi -> 0).

    Returns ``(k, arc_length, theta_end)``.
    """
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    chord = end - start
    d = np.hypot(chord[..., 0], chord[..., 1])
    phi = wrap_angle(np.arctan2(chord[..., 1], chord[..., 0]) - np.asarray(theta_start, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(d > 0, 2.0 * np.sin(phi) / np.where(d > 0, d, 1.0), np.nan)
    arc_length = d / np.sinc(phi / np.pi)  # np.sinc(x) = sin(pi x)/(pi x)
    return k, arc_length, np.asarray(theta_start, dtype=float) + 2.0 * phi


def curvatures_from_markers(markers: ArrayLike, theta0: float = np.pi / 2) -> tuple[Array, Array, Array]:
    """Chain Alg. 1 along the arm: curvatures, arc lengths and tangents from n+1 markers.

    ``markers`` is ``(..., n+1, 2)``: the base and every segment end. Each
    segment's start tangent is the previous segment's end tangent, starting
    from the known base angle ``theta0`` (the paper's a priori information).
    Returns ``(k, lengths, tangents)`` of shapes ``(..., n)``, ``(..., n)`` and
    ``(..., n+1)`` (tangent angles at the markers).
    """
    markers = np.asarray(markers, dtype=float)
    if markers.ndim < 2 or markers.shape[-1] != 2 or markers.shape[-2] < 2:
        raise ValueError(f"markers must have shape (..., n+1, 2) with n >= 1, got {markers.shape}")
    n = markers.shape[-2] - 1
    chord = np.diff(markers, axis=-2)
    d = np.hypot(chord[..., 0], chord[..., 1])
    chi = np.arctan2(chord[..., 1], chord[..., 0])
    # Only the tangent recursion is sequential (each start tangent is the
    # previous arc's end tangent, theta + 2 phi); everything else is vectorized.
    tangents = np.empty((*markers.shape[:-2], n + 1))
    tangents[..., 0] = theta0
    phi = np.empty(chi.shape)
    if chi.ndim == 1:  # one arm: the recursion on Python floats is 10x cheaper than on 0-d arrays
        theta = float(theta0)
        for i, c in enumerate(chi.tolist()):
            p = _wrap_scalar(c - theta)
            phi[i] = p
            theta += 2.0 * p
            tangents[i + 1] = theta
    else:
        for i in range(n):
            phi[..., i] = wrap_angle(chi[..., i] - tangents[..., i])
            tangents[..., i + 1] = tangents[..., i] + 2.0 * phi[..., i]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(d > 0, 2.0 * np.sin(phi) / np.where(d > 0, d, 1.0), np.nan)
    return k, d / np.sinc(phi / np.pi), tangents


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_ik`."""

    curvatures: Array
    """Solution curvatures, 1/m, shape (n,)."""
    iterations: int
    """Iterations run."""
    position_error: float
    """Largest position error over the controlled points at the solution, m."""
    rotation_error: float
    """Largest absolute orientation error over the controlled points, rad."""
    converged: bool
    """True when both errors are within tolerance."""


def _pose_error(target: Array, pose: Array) -> Array:
    err = target - pose
    err[..., 2] = wrap_angle(err[..., 2])
    return err


def solve_ik(
    target: ArrayLike,
    lengths: ArrayLike,
    points: ArrayLike,
    k_init: ArrayLike,
    theta0: float = np.pi / 2,
    *,
    method: IKMethod = "transpose",
    rotation_weight: float = 0.05,
    k_limit: float = 35.0,
    max_iterations: int = 100,
    position_tolerance: float = 1e-4,
    rotation_tolerance: float = np.deg2rad(0.1),
    damping: float = 1e-3,
    step_size: float | None = None,
) -> IKResult:
    """Iterative inverse kinematics (paper Alg. 3) toward target pose(s).

    ``target`` is ``(P, 3)`` poses ``(x, y, theta)`` for the ``P`` controlled
    ``points``. The pose error is weighted: positions in m, orientations
    (wrapped to (-pi, pi]) times ``rotation_weight`` (m/rad, a length scale
    that makes one radian worth that many metres); ``theta`` of a target may
    be NaN to leave that orientation free.

    ``method="transpose"`` is the paper's Jacobian-transpose step
    ``dk = alpha J^T e`` with the step size that minimizes the linearized error
    along that direction, ``alpha = <e, J J^T e> / |J J^T e|^2`` (Buss 2004);
    it decreases the error every iteration for small enough steps and is the
    rule used here; ``step_size`` fixes alpha instead (the paper's constant
    "step size correction"; docs/control.md compares both). ``method="dls"`` is damped least squares,
    ``dk = J^T (J J^T + lambda^2 I)^-1 e`` with ``lambda = damping``
    (better conditioned, converges in a few iterations; beyond the paper).
    Curvatures are clipped to ``+-k_limit`` after every step. Iteration stops
    when all points are within ``position_tolerance`` (m) and
    ``rotation_tolerance`` (rad), after ``max_iterations``, or (dls) when no
    step lowers the error; an unreachable target returns the closest
    configuration found with ``converged=False``.
    """
    target = np.atleast_2d(np.asarray(target, dtype=float))
    k = np.clip(np.asarray(k_init, dtype=float).copy(), -k_limit, k_limit)
    if k.ndim != 1:
        raise ValueError(f"k_init must be a 1-D curvature vector, got shape {k.shape}")
    lengths = _as_lengths(lengths, k.shape[0])
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if target.shape != (pts.shape[0], 3):
        raise ValueError(f"target must have shape ({pts.shape[0]}, 3) for {pts.shape[0]} points, got {target.shape}")
    if not np.all(np.isfinite(target[:, :2])):
        raise ValueError("target positions must be finite")
    if method not in ("transpose", "dls"):
        raise ValueError(f"method must be 'transpose' or 'dls', got {method!r}")
    free_rotation = np.isnan(target[:, 2])
    weights = np.tile([1.0, 1.0, rotation_weight], (pts.shape[0], 1))
    weights[free_rotation, 2] = 0.0
    target = np.where(np.isnan(target), 0.0, target)

    def errors(kv: Array) -> tuple[Array, float, float]:
        err = _pose_error(target, point_poses(kv, lengths, pts, theta0))
        pos = float(np.max(np.hypot(err[:, 0], err[:, 1])))
        rot = float(np.max(np.where(free_rotation, 0.0, np.abs(err[:, 2]))))
        return err, pos, rot

    err, pos, rot = errors(k)
    cost = float(np.sum((err * weights) ** 2))
    lam = damping
    it = 0
    while it < max_iterations and not (pos <= position_tolerance and rot <= rotation_tolerance):
        it += 1
        J = (jacobian(k, lengths, pts, theta0) * weights[:, :, None]).reshape(-1, k.shape[0])
        e = (err * weights).reshape(-1)
        if method == "transpose":
            g = J.T @ e
            jg = J @ g
            denom = float(jg @ jg)
            if denom <= 0.0:
                break  # at a stationary point of the weighted error
            alpha = float(e @ jg) / denom if step_size is None else step_size
            k = np.clip(k + alpha * g, -k_limit, k_limit)
            err, pos, rot = errors(k)
            continue
        # Levenberg-Marquardt schedule: accept a step only if it lowers the weighted
        # error, then trust the linearization more (smaller lambda); else damp more.
        JJt = J @ J.T
        while True:
            k_new = np.clip(k + J.T @ np.linalg.solve(JJt + lam**2 * np.eye(J.shape[0]), e), -k_limit, k_limit)
            err_new, pos_new, rot_new = errors(k_new)
            cost_new = float(np.sum((err_new * weights) ** 2))
            if cost_new < cost or lam > 1e3:
                break
            lam *= 4.0
        if cost_new >= cost:
            break  # no damping gives progress: a local minimum or the workspace boundary
        k, err, pos, rot, cost = k_new, err_new, pos_new, rot_new, cost_new
        lam = max(lam * 0.25, 1e-9)
    return IKResult(
        curvatures=k,
        iterations=it,
        position_error=pos,
        rotation_error=rot,
        converged=bool(pos <= position_tolerance and rot <= rotation_tolerance),
    )


def solve_ik_batch(
    targets: ArrayLike,
    lengths: ArrayLike,
    points: ArrayLike,
    k_init: ArrayLike,
    theta0: float = np.pi / 2,
    *,
    method: IKMethod = "transpose",
    rotation_weight: float = 0.05,
    k_limit: float = 35.0,
    max_iterations: int = 100,
    position_tolerance: float = 1e-4,
    rotation_tolerance: float = np.deg2rad(0.1),
    damping: float = 1e-3,
    step_size: float | None = None,
) -> list[IKResult]:
    """:func:`solve_ik` for ``B`` arms at once: ``targets`` ``(B, P, 3)``, ``k_init`` ``(B, n)``, the same
    ``points`` on every arm; one :class:`IKResult` per arm, each exactly (bit for bit) what
    :func:`solve_ik` returns for that arm alone.

    Every arm iterates until its own tolerances or ``max_iterations``; the forward kinematics and
    Jacobians of the arms still iterating are evaluated in one broadcast call (elementwise, so each
    row's numbers are its own), and each arm's step is the same matrix-vector arithmetic as
    :func:`solve_ik`'s. ``method="dls"`` solves the arms one by one."""
    targets = np.asarray(targets, dtype=float)
    k0 = np.asarray(k_init, dtype=float)
    if targets.ndim != 3 or k0.ndim != 2 or targets.shape[0] != k0.shape[0]:
        raise ValueError(f"targets must be (B, P, 3) and k_init (B, n) for the same B, got {targets.shape}, {k0.shape}")
    settings: dict[str, Any] = {
        "method": method, "rotation_weight": rotation_weight, "k_limit": k_limit, "max_iterations": max_iterations,
        "position_tolerance": position_tolerance, "rotation_tolerance": rotation_tolerance, "damping": damping,
        "step_size": step_size,
    }  # fmt: skip
    if method != "transpose" or targets.shape[0] < 2:
        return [solve_ik(t, lengths, points, k, theta0, **settings) for t, k in zip(targets, k0, strict=True)]
    n = k0.shape[1]
    lengths = _as_lengths(lengths, n)
    seg, s = _check_points(points, lengths)
    if targets.shape[1:] != (seg.shape[0], 3):
        raise ValueError(f"targets must be (B, {seg.shape[0]}, 3) for {seg.shape[0]} points, got {targets.shape}")
    if not np.all(np.isfinite(targets[..., :2])):
        raise ValueError("target positions must be finite")
    k = np.clip(k0.copy(), -k_limit, k_limit)
    free_rotation = np.isnan(targets[..., 2])  # (B, P)
    weights = np.tile([1.0, 1.0, rotation_weight], (*targets.shape[:2], 1))
    weights[free_rotation, 2] = 0.0
    targets = np.where(np.isnan(targets), 0.0, targets)
    bounds = np.empty((len(k), n + 1, 3))
    poses = np.empty(targets.shape)
    err = np.empty(targets.shape)
    pos, rot = np.empty(len(k)), np.empty(len(k))

    def evaluate(rows: NDArray[np.intp]) -> None:  # the forward kinematics and errors of these rows' k
        kr = k[rows]
        bounds[rows] = b = _boundary(kr, lengths, theta0, np.zeros(2))
        poses[rows] = pose = _points(b, kr, seg, s)
        err[rows] = e = _pose_error(targets[rows], pose)
        pos[rows] = np.max(np.hypot(e[..., 0], e[..., 1]), axis=-1)
        rot[rows] = np.max(np.where(free_rotation[rows], 0.0, np.abs(e[..., 2])), axis=-1)

    evaluate(np.arange(len(k)))
    iterations = np.zeros(len(k), dtype=int)
    stalled = np.zeros(len(k), dtype=bool)
    while True:
        done = (pos <= position_tolerance) & (rot <= rotation_tolerance)
        rows = np.flatnonzero(~done & ~stalled & (iterations < max_iterations))
        if rows.size == 0:
            break
        iterations[rows] += 1
        J = _jacobian(k[rows], lengths, seg, s, bounds[rows], poses[rows]) * weights[rows][..., None]
        J = J.reshape(len(rows), -1, n)
        e = (err[rows] * weights[rows]).reshape(len(rows), -1)
        # Stacked matmuls: per row the same BLAS products as solve_ik's J.T @ e, J @ g, jg @ jg, e @ jg.
        g = (J.transpose(0, 2, 1) @ e[..., None])[..., 0]
        jg = (J @ g[..., None])[..., 0]
        denom = (jg[:, None, :] @ jg[..., None])[:, 0, 0]
        stalled[rows[denom <= 0.0]] = True  # at a stationary point of the weighted error
        go = denom > 0.0
        rows, g = rows[go], g[go]
        if step_size is None:
            alpha = (e[go][:, None, :] @ jg[go][..., None])[:, 0, 0] / denom[go]
        else:
            alpha = np.full(len(rows), float(step_size))
        k[rows] = np.clip(k[rows] + alpha[:, None] * g, -k_limit, k_limit)
        evaluate(rows)
    converged = (pos <= position_tolerance) & (rot <= rotation_tolerance)
    return [
        IKResult(k[b].copy(), int(iterations[b]), float(pos[b]), float(rot[b]), bool(converged[b]))
        for b in range(len(k))
    ]


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # names release 0.1 had here

    return _compat.moved_name(__name__, name)
