"""The trunk as pieces (circular arcs and straight connectors) and the closed-form clearances over them (numpy).

A piece starts at ``point`` with unit tangent ``t`` and unit bending direction ``e`` (perpendicular to ``t``;
the arc bends away from it, toward ``-e``), has curvature ``kappa >= 0`` and length ``length``; a connector is
a piece with ``kappa = 0``. At arc ``u`` along it, with ``theta = kappa u``,

``p(u) = point - kappa u^2 B(theta) e + u sinc(theta) t`` and ``t(u) = -sin(theta) e + cos(theta) t``,

``B(theta) = (1 - cos theta) / theta^2 = sinc(theta / 2)^2 / 2``: no division by kappa, exact at kappa = 0.
See :mod:`planner.clearance._check` for the derivations of the closed forms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.kinematics import section_frames

TWO_PI = 2.0 * math.pi
#: Below this curvature (1/m) the nearest point of a piece to a point is taken as on its chord (the error in
#: the arc parameter is below 1e-12 of the piece's length; the distance is evaluated exactly there).
STRAIGHT_BELOW = 1e-9


@dataclass(frozen=True, eq=False)
class Pieces:
    """The arcs and connectors of one or many shapes, base to tip.

    Attributes
    ----------
    point, tangent, bend : ndarray, shape (..., P, 3)
        Start point (m), unit tangent there and unit bending direction (the arc bends toward ``-bend``).
    kappa, length, start : ndarray, shape (..., P)
        Curvature (1/m, 0 for a connector), length (m) and arc length from the base to the start (m).
    radius : ndarray, shape (P,)
        Trunk radius (m) of each piece (a connector has its section's).
    """

    point: np.ndarray
    tangent: np.ndarray
    bend: np.ndarray
    kappa: np.ndarray
    length: np.ndarray
    start: np.ndarray
    radius: np.ndarray


def bow_from_angle(theta):
    """``B(theta) = (1 - cos theta) / theta^2 = sinc(theta / 2)^2 / 2`` (1/2 at 0), elementwise."""
    return 0.5 * np.sinc(np.asarray(theta) / TWO_PI) ** 2


def sinc_from_angle(theta):
    """``sin(theta) / theta`` (1 at 0), elementwise."""
    return np.sinc(np.asarray(theta) / math.pi)


def pieces_from_configs(robot, config: np.ndarray) -> Pieces:
    """The pieces of shapes ``config`` (..., n_sections, 3) (already validated) of ``robot``."""
    frames = section_frames(robot, config)
    cols = {key: [] for key in ("point", "tangent", "bend", "kappa", "length", "start")}
    radius = []
    arc = np.zeros(config.shape[:-2])

    def add(point, tangent, bend, kappa, length, r):
        nonlocal arc
        cols["point"].append(point)
        cols["tangent"].append(tangent)
        cols["bend"].append(bend)
        cols["kappa"].append(np.broadcast_to(kappa, arc.shape))
        cols["length"].append(np.broadcast_to(length, arc.shape))
        cols["start"].append(arc)
        radius.append(r)
        arc = arc + length

    for j, section in enumerate(robot.sections):
        s, kappa, phi = config[..., j, 0], config[..., j, 1], config[..., j, 2]
        frame = frames[..., j, :3, :]
        point, tangent = frame[..., 3], frame[..., 2]
        bend = frame[..., 0] * np.cos(phi)[..., None] + frame[..., 1] * np.sin(phi)[..., None]
        add(point, tangent, bend, kappa, s, section.outer_radius)
        if section.connector:
            theta = (kappa * s)[..., None]
            end = (
                point
                - (kappa * s * s)[..., None] * bow_from_angle(theta) * bend
                + s[..., None] * sinc_from_angle(theta) * tangent
            )
            end_tangent = np.cos(theta) * tangent - np.sin(theta) * bend
            end_bend = np.cos(theta) * bend + np.sin(theta) * tangent
            add(end, end_tangent, end_bend, 0.0, section.connector, section.outer_radius)
    return Pieces(
        point=np.stack(cols["point"], axis=-2),
        tangent=np.stack(cols["tangent"], axis=-2),
        bend=np.stack(cols["bend"], axis=-2),
        kappa=np.stack(cols["kappa"], axis=-1),
        length=np.stack(cols["length"], axis=-1),
        start=np.stack(cols["start"], axis=-1),
        radius=np.array(radius),
    )


def turns_from_pieces(pieces: Pieces) -> int:
    """How many candidate angles per full turn a piece can hold: 1 + the most whole turns any piece bends."""
    return 1 + int(np.max(pieces.kappa * pieces.length, initial=0.0) // TWO_PI)


def arc_from_angle(theta, kappa, low, high):
    """Arc ``u`` (...) at bending angle ``theta`` (already within ``[kappa low, kappa high]``), clipped to
    ``[low, high]``; ``low`` where the piece is straight (its angle is 0 throughout)."""
    bent = kappa > 0.0
    return np.clip(np.where(bent, theta / np.where(bent, kappa, 1.0), low), low, high)


def mount_clearance_from_pieces(pieces: Pieces, point, normal, exempt: float = 0.0) -> np.ndarray:
    """The least height (m) of the trunk's surface above the plane through ``point`` (3,) with unit ``normal``
    (3,), shape (...): exact, the minimum of the lowest point of the trunk's cross-section over every piece.

    ``exempt`` (m): the first ``exempt`` of arc from the base is left out (``inf`` if that is all of it).
    """
    n = np.asarray(normal, dtype=float)
    height = (pieces.point - np.asarray(point, dtype=float)) @ n  # a
    c = pieces.tangent @ n
    b = -(pieces.bend @ n)
    kappa, length, r = pieces.kappa, pieces.length, pieces.radius
    low = np.maximum(exempt - pieces.start, 0.0)
    empty = low > length
    low = np.minimum(low, length)

    def lowest(u):
        theta = kappa * u
        up = height + b * kappa * u * u * bow_from_angle(theta) + c * u * sinc_from_angle(theta)
        across = b * np.sin(theta) + c * np.cos(theta)
        return up - r * np.sqrt(np.maximum(1.0 - across * across, 0.0))

    best = np.minimum(lowest(low), lowest(length))
    # interior minima at psi = theta + delta = 0 mod 2 pi (and at pi mod 2 pi too where kappa r A >= 1)
    delta = np.arctan2(c, b)
    lo, hi = kappa * low, kappa * length
    steps = [0.0] if float(np.max(kappa * r, initial=0.0)) < 1.0 else [0.0, math.pi]
    for shift in steps:
        first = TWO_PI * np.ceil((lo + delta - shift) / TWO_PI) - delta + shift
        for k in range(turns_from_pieces(pieces)):
            theta = np.clip(first + TWO_PI * k, lo, hi)
            best = np.minimum(best, lowest(arc_from_angle(theta, kappa, low, length)))
    return np.min(np.where(empty, np.inf, best), axis=-1)


def sphere_distance_from_pieces(pieces: Pieces, center) -> np.ndarray:
    """The least distance (m) of each piece's backbone from ``center`` (3,), shape (..., P): exact.

    With ``d = center - point``, the squared distance at arc ``u`` is
    ``|d|^2 + 2 u^2 B(theta) (1 + kappa d.e) - 2 u sinc(theta) d.t``; over the full circle it is least at
    ``theta* = atan2(kappa d.t, 1 + kappa d.e)`` and grows both ways to ``theta* + pi``, so the least over the
    piece is at ``theta*`` (mod 2 pi) if the piece reaches it, else at an end.
    """
    d = np.asarray(center, dtype=float) - pieces.point
    dt = np.einsum("...i,...i->...", d, pieces.tangent)
    de = np.einsum("...i,...i->...", d, pieces.bend)
    dd = np.einsum("...i,...i->...", d, d)
    kappa, length = pieces.kappa, pieces.length

    def squared(u):
        theta = kappa * u
        return dd + 2.0 * u * u * bow_from_angle(theta) * (1.0 + kappa * de) - 2.0 * dt * u * sinc_from_angle(theta)

    best = np.minimum(dd, squared(length))
    nearest = np.mod(np.arctan2(kappa * dt, 1.0 + kappa * de), TWO_PI)
    straight = kappa < STRAIGHT_BELOW
    along = np.clip(dt, 0.0, length)
    for k in range(turns_from_pieces(pieces)):
        theta = np.clip(nearest + TWO_PI * k, 0.0, kappa * length)
        u = np.where(straight, along, arc_from_angle(theta, kappa, 0.0, length))
        best = np.minimum(best, squared(u))
    return np.sqrt(np.maximum(best, 0.0))


def points_from_pieces(point, tangent, bend, kappa, length, count: int) -> np.ndarray:
    """``count`` points (..., count, 3) evenly spaced along pieces (point, tangent, bend (..., 3); kappa,
    length (...)), both ends included."""
    u = length[..., None] * np.linspace(0.0, 1.0, count)
    theta = kappa[..., None] * u
    inward = (kappa[..., None] * u * u * bow_from_angle(theta))[..., None]
    forward = (u * sinc_from_angle(theta))[..., None]
    return point[..., None, :] - inward * bend[..., None, :] + forward * tangent[..., None, :]


def midpoints_from_pieces(pieces: Pieces) -> tuple[np.ndarray, np.ndarray]:
    """Each piece's point at half its length (..., P, 3) and the farthest any of its points is from it (...,
    P): the chord of half the piece, ``(length / 2) sinc(kappa length / 4)`` while the half bends at most
    pi (beyond, half the length, which exceeds the circle's diameter) (m)."""
    half = 0.5 * pieces.length
    theta = pieces.kappa * half
    inward = (pieces.kappa * half * half * bow_from_angle(theta))[..., None]
    mid = pieces.point - inward * pieces.bend + (half * sinc_from_angle(theta))[..., None] * pieces.tangent
    return mid, np.where(theta <= math.pi, half * sinc_from_angle(0.5 * theta), half)


def dip_from_samples(least, spacing, kappa, reach):
    """How far (m) a convex obstacle's clearance can dip between samples ``spacing`` apart along a piece of
    curvature ``kappa`` whose least sampled clearance is ``least`` (m), ``reach`` (m) being the trunk radius
    plus the margin plus the obstacle's core radius (a capsule's radius: its signed distance is the distance
    to its segment less that); elementwise.

    The distance ``g`` to the obstacle's core is 1-Lipschitz: between two samples it is at least the smaller
    less half the spacing, so everywhere at least ``depth = reach + least - spacing / 2``. Outside a convex
    set its Hessian is at most ``1 / distance``; along a curve of curvature ``kappa`` at unit speed ``g'' <=
    kappa + 1 / depth`` then (``depth > 0``), and ``g`` dips at most ``(kappa + 1 / depth) spacing^2 / 8`` below
    the chord of two samples. The smaller of the two bounds.
    """
    depth = reach + least - 0.5 * spacing
    curved = (kappa + 1.0 / np.where(depth > 0.0, depth, 1.0)) * spacing * spacing / 8.0
    return np.where(depth > 0.0, np.minimum(curved, 0.5 * spacing), 0.5 * spacing)


def split_pieces(point, tangent, bend, kappa, length, parts: int):
    """Each of the pieces (point, tangent, bend (Q, 3); kappa, length (Q,)) as ``parts`` equal consecutive
    pieces: point, tangent, bend (Q, parts, 3); kappa, length (Q, parts)."""
    u = length[:, None] * (np.arange(parts) / parts)
    theta = (kappa[:, None] * u)[..., None]
    inward = (kappa[:, None] * u * u)[..., None] * bow_from_angle(theta)
    forward = u[..., None] * sinc_from_angle(theta)
    b, t = bend[:, None, :], tangent[:, None, :]
    points = point[:, None, :] - inward * b + forward * t
    cos, sin = np.cos(theta), np.sin(theta)
    shape = (len(kappa), parts)
    return (
        points,
        cos * t - sin * b,
        cos * b + sin * t,
        np.broadcast_to(kappa[:, None], shape),
        np.broadcast_to((length / parts)[:, None], shape),
    )


def sampled_clearance_from_pieces(
    pieces: Pieces, obstacle, margin: float, count: int, accurate: bool, parts: int = 16
) -> np.ndarray:
    """The least clearance (m) of the trunk from a convex ``obstacle`` (its signed ``distance``) with
    ``margin``, shape (...): at most the true one.

    Each piece first gets the bound ``distance(midpoint) - reach - radius - margin`` (the signed distance is
    1-Lipschitz and every point of the piece is within ``reach`` of its midpoint, :func:`midpoints_from_pieces`).
    The pieces whose bound is below a threshold -- 0, or with ``accurate`` ``max(0, the least clearance at
    any midpoint)``, so that every piece that can hold the least clearance is refined -- are split into
    ``parts`` pieces bounded the same way, and those still below it are sampled with the spacing of
    ``count`` points per whole piece; a sampled part keeps the larger of its bound and its least sampled
    clearance less :func:`dip_from_samples`. The sign of the result does not depend on ``accurate``.
    """
    mid, reach = midpoints_from_pieces(pieces)
    at_mid = obstacle.distance(mid) - pieces.radius - margin
    value = at_mid - reach
    batch = value.shape[:-1]
    flat_value = value.reshape(-1, value.shape[-1])
    threshold = np.zeros(flat_value.shape[0])
    if accurate:
        threshold = np.maximum(np.min(at_mid.reshape(flat_value.shape), axis=-1), 0.0)
    shape_index, piece_index = np.nonzero(flat_value < threshold[:, None])
    if shape_index.size:
        take = np.ravel_multi_index((shape_index, piece_index), flat_value.shape)
        flat = [
            x.reshape(-1, *x.shape[len(batch) + 1 :])[take]
            for x in (pieces.point, pieces.tangent, pieces.bend, pieces.kappa, pieces.length)
        ]
        radius = pieces.radius[piece_index][:, None]
        point, tangent, bend, kappa, length = split_pieces(*flat, parts)
        sub = Pieces(point, tangent, bend, kappa, length, np.zeros_like(length), radius)  # (start unused)
        sub_mid, sub_reach = midpoints_from_pieces(sub)
        sub_at_mid = obstacle.distance(sub_mid) - radius - margin
        sub_value = sub_at_mid - sub_reach
        if accurate:  # the parts' midpoints are points of the trunk too
            np.minimum.at(threshold, shape_index, np.min(sub_at_mid, axis=-1))
            threshold = np.maximum(threshold, 0.0)
        q, k = np.nonzero(sub_value < threshold[shape_index][:, None])
        if q.size:
            per_part = max(2, math.ceil((count - 1) / parts) + 1)
            samples = points_from_pieces(point[q, k], tangent[q, k], bend[q, k], kappa[q, k], length[q, k], per_part)
            least = np.min(obstacle.distance(samples), axis=-1) - radius[q, 0] - margin
            core = obstacle.radius if obstacle.kind == "capsule" else 0.0
            spacing = length[q, k] / (per_part - 1)
            dip = dip_from_samples(least, spacing, kappa[q, k], radius[q, 0] + margin + core)
            sub_value[q, k] = np.maximum(least - dip, sub_value[q, k])
        flat_value[shape_index, piece_index] = np.maximum(
            np.min(sub_value, axis=-1), flat_value[shape_index, piece_index]
        )
    return np.min(flat_value, axis=-1).reshape(batch)
