"""Measurement records and their validation: one small dataclass per kind.

The log (docs/log-format.md) and the Zenoh wire format (docs/wire.md) carry the same fields, so
both decode through `from_fields` here. Validation is strict: a missing field, a wrong type, a
non-finite number or a covariance that is not symmetric positive definite raises
`MessageError`, which the caller counts and reports without stopping the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vitagloc.geometry import cholesky3
from vitagloc.planar_pose import PlanarPose


class MessageError(ValueError):
    """A record that cannot be used: the message names the field and the problem."""


@dataclass(frozen=True)
class Odom:
    """Body-frame motion of base_link from the previous odom record's `t` to this `t`."""

    t: float
    dx: float
    dy: float
    dyaw: float
    sigma: tuple[float, float, float] | None = None

    kind = "odom"


@dataclass(frozen=True)
class ImuYaw:
    """Heading read from the IMU at `t`; a constant offset to the map frame is allowed."""

    t: float
    yaw: float
    sigma: float | None = None

    kind = "imu_yaw"


@dataclass(frozen=True)
class Fix:
    """Pose of base_link in map at `t` from a marker; `cov` is 3×3 row-major in map axes."""

    t: float
    x: float
    y: float
    yaw: float
    cov: tuple[float, ...] | None = None
    marker: int | None = None
    family: str | None = None
    range: float | None = None
    alt: PlanarPose | None = None
    # Set by the service's marker watch (graph/marker_watch.py) on a fix of a marker it suspects
    # has moved; never on the wire. Such a fix is no evidence of a heading jump.
    suspect: bool = False

    kind = "fix"

    @property
    def pose(self) -> PlanarPose:
        """The fix's pose of base_link in map."""
        return PlanarPose(self.x, self.y, self.yaw)

    def cov_matrix(self) -> np.ndarray | None:
        """The covariance as a 3×3 array, or None when the robot defaults apply."""
        return None if self.cov is None else np.array(self.cov, dtype=float).reshape(3, 3)


@dataclass(frozen=True)
class Truth:
    """Ground-truth position (and optionally heading) of base_link in map at `t`."""

    t: float
    x: float
    y: float
    yaw: float | None = None

    kind = "truth"


@dataclass(frozen=True)
class MarkerObs:
    """One marker as the camera saw it at exposure time `t`, before any map: its pose in the
    camera's optical frame (`X_cam = R(rvec)·X_marker + tvec`), the 6×6 covariance over
    (rvec, tvec) row-major, and the optical frame in base_link as x, y, z, qx, qy, qz, qw."""

    t: float
    marker: int
    family: str
    size: float
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]
    T_base_camera: tuple[float, ...]
    cov: tuple[float, ...] | None = None
    alt_rvec: tuple[float, ...] | None = None
    alt_tvec: tuple[float, ...] | None = None
    alt_reproj_px: float | None = None
    reproj_px: float | None = None

    kind = "marker"


Measurement = Odom | ImuYaw | Fix | Truth | MarkerObs


@dataclass(frozen=True)
class InitialPose:
    """A known start pose with its standard deviations (x, y, yaw)."""

    x: float
    y: float
    yaw: float
    sigma: tuple[float, float, float] = (0.05, 0.05, 0.02)

    @property
    def pose(self) -> PlanarPose:
        """The start pose."""
        return PlanarPose(self.x, self.y, self.yaw)


@dataclass(frozen=True)
class PoseEstimate:
    """One published pose: map-frame (x, y, yaw) at `t` with its 3×3 covariance in map axes."""

    t: float
    x: float
    y: float
    yaw: float
    cov: tuple[float, ...] | None = None


_object_new = object.__new__


def odom_of(
    t: float, dx: float, dy: float, dyaw: float, sigma: tuple[float, float, float] | None
) -> Odom:
    """`Odom(t, dx, dy, dyaw, sigma)`, made the cheap way: a frozen dataclass's __init__ sets
    each field through object.__setattr__, several times slower, and one is made per message
    (tests/test_wire.py keeps it equal to the constructor)."""
    m = _object_new(Odom)
    d = m.__dict__
    d["t"], d["dx"], d["dy"], d["dyaw"], d["sigma"] = t, dx, dy, dyaw, sigma
    return m


def pose_estimate_of(
    t: float, x: float, y: float, yaw: float, cov: tuple[float, ...] | None
) -> PoseEstimate:
    """`PoseEstimate(t, x, y, yaw, cov)` made the cheap way (see `odom_of`): one is published
    per odometry step."""
    p = _object_new(PoseEstimate)
    d = p.__dict__
    d["t"], d["x"], d["y"], d["yaw"], d["cov"] = t, x, y, yaw, cov
    return p


def _opt(d: dict[str, Any], key: str) -> float | None:
    """An optional finite number field (absent or null: None)."""
    v = d.get(key)
    if type(v) is float and v - v == 0.0:  # the usual case first: a finite float (inf - inf is nan)
        return v
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"field '{key}' must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v):
        raise MessageError(f"field '{key}' is not finite ({v})")
    return v


def _req(d: dict[str, Any], key: str) -> float:
    """A required finite number field."""
    v = _opt(d, key)
    if v is None:
        raise MessageError(f"missing field '{key}'")
    return v


def _numbers(d: dict[str, Any], key: str, n: int) -> tuple[float, ...] | None:
    if key not in d or d[key] is None:
        return None
    v = d[key]
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise MessageError(f"field '{key}' must be a list of {n} numbers")
    out = []
    for i, item in enumerate(v):
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise MessageError(f"field '{key}[{i}]' must be a number")
        f = float(item)
        if not math.isfinite(f):
            raise MessageError(f"field '{key}[{i}]' is not finite ({f})")
        out.append(f)
    return tuple(out)


def _sigma3(d: dict[str, Any]) -> tuple[float, float, float] | None:
    s = _numbers(d, "sigma", 3)
    if s is None:
        return None
    if min(s) <= 0.0:
        raise MessageError("field 'sigma' must be positive")
    return (s[0], s[1], s[2])


def _clearly_spd(c: tuple[float, ...]) -> bool:
    """Whether nine finite floats are a 3×3 matrix that numpy's `allclose(m, m.T, rtol=1e-6,
    atol=1e-12)` finds symmetric and whose Cholesky factor (of the lower triangle, as
    `np.linalg.cholesky` reads it) has pivots well clear of zero: then `check_covariance`
    accepts it, decided here in plain floats at a fraction of the cost. False means: ask
    numpy (a matrix that is not, or only just, positive definite, or anything unusual)."""
    if len(c) != 9 or not all(type(v) is float and v - v == 0.0 for v in c):
        return False
    for i, j in ((1, 3), (2, 6), (5, 7)):  # (0,1), (0,2), (1,2) and their mirrors
        a, b = c[i], c[j]
        if not (abs(a - b) <= 1e-12 + 1e-6 * abs(b) and abs(b - a) <= 1e-12 + 1e-6 * abs(a)):
            return False
    return cholesky3(c, 1e-9) is not None


def check_covariance(cov: tuple[float, ...], key: str = "cov") -> tuple[float, ...]:
    """Return `cov` if it is a symmetric positive definite 3×3 matrix, else raise MessageError."""
    if _clearly_spd(cov):  # the same answer as below, without numpy (a fix a tenth of a second)
        c = cov
        return tuple((c[i] + c[3 * (i % 3) + i // 3]) / 2.0 for i in range(9))
    m = np.array(cov, dtype=float).reshape(3, 3)
    if not np.allclose(m, m.T, rtol=1e-6, atol=1e-12):
        raise MessageError(f"field '{key}' is not symmetric")
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        raise MessageError(f"field '{key}' is not positive definite") from None
    return tuple(float(v) for v in ((m + m.T) / 2.0).ravel())


def odom_from_fields(d: dict[str, Any]) -> Odom:
    """Validate an odom record."""
    return Odom(_req(d, "t"), _req(d, "dx"), _req(d, "dy"), _req(d, "dyaw"), _sigma3(d))


def imu_from_fields(d: dict[str, Any]) -> ImuYaw:
    """Validate an imu_yaw record; `sigma` may be a number or a one-element list."""
    sigma = d.get("sigma")
    if isinstance(sigma, (list, tuple)):
        if len(sigma) != 1:
            raise MessageError("field 'sigma' of imu_yaw must be one number")
        d = {**d, "sigma": sigma[0]}
    s = _opt(d, "sigma")
    if s is not None and s <= 0.0:
        raise MessageError("field 'sigma' must be positive")
    return ImuYaw(_req(d, "t"), _req(d, "yaw"), s)


def fix_from_fields(d: dict[str, Any]) -> Fix:
    """Validate a fix record; `sigma` becomes a diagonal `cov`."""
    cov = _numbers(d, "cov", 9)
    if cov is not None:
        cov = check_covariance(cov)
    else:
        s = _sigma3(d)
        if s is not None:
            cov = (s[0] ** 2, 0.0, 0.0, 0.0, s[1] ** 2, 0.0, 0.0, 0.0, s[2] ** 2)
    marker = d.get("marker")
    if marker is not None and (isinstance(marker, bool) or not isinstance(marker, int)):
        raise MessageError("field 'marker' must be an integer id")
    family = d.get("family")
    if family is not None and not isinstance(family, str):
        raise MessageError("field 'family' must be a string")
    alt = d.get("alt")
    alt_pose = None
    if alt is not None:
        if not isinstance(alt, dict):
            raise MessageError("field 'alt' must be an object {x, y, yaw}")
        try:
            alt_pose = PlanarPose(_req(alt, "x"), _req(alt, "y"), _req(alt, "yaw"))
        except MessageError as exc:
            raise MessageError(f"in 'alt': {exc}") from None
    rng = _opt(d, "range")
    return Fix(
        _req(d, "t"),
        _req(d, "x"),
        _req(d, "y"),
        _req(d, "yaw"),
        cov,
        marker,
        family,
        rng,
        alt_pose,
    )


def truth_from_fields(d: dict[str, Any]) -> Truth:
    """Validate a truth record."""
    return Truth(_req(d, "t"), _req(d, "x"), _req(d, "y"), _opt(d, "yaw"))


def _check_cov6(cov: tuple[float, ...]) -> tuple[float, ...]:
    """`cov` (36 numbers) if it is a symmetric positive definite 6×6 matrix, symmetrised."""
    m = np.array(cov, dtype=float).reshape(6, 6)
    if not np.allclose(m, m.T, rtol=1e-6, atol=1e-15):
        raise MessageError("field 'cov' is not symmetric")
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        raise MessageError("field 'cov' is not positive definite") from None
    return tuple(float(v) for v in ((m + m.T) / 2.0).ravel())


def _vec3(d: dict[str, Any], key: str) -> tuple[float, float, float]:
    v = _numbers(d, key, 3)
    if v is None:
        raise MessageError(f"missing field '{key}'")
    return (v[0], v[1], v[2])


def _mount(d: dict[str, Any]) -> tuple[float, ...]:
    """T_base_camera as x, y, z, qx, qy, qz, qw with the quaternion normalised."""
    v = _numbers(d, "T_base_camera", 7)
    if v is None:
        raise MessageError("missing field 'T_base_camera'")
    n = math.sqrt(sum(q * q for q in v[3:]))
    if not 0.5 < n < 2.0:
        raise MessageError("field 'T_base_camera' must end with a unit quaternion qx, qy, qz, qw")
    return (*v[:3], *(q / n for q in v[3:]))


def marker_from_fields(d: dict[str, Any]) -> MarkerObs:
    """Validate a marker record; `sigma` (6) becomes a diagonal `cov`; the translation must lie
    in front of the camera (tvec z > 0)."""
    marker = d.get("marker")
    if isinstance(marker, bool) or not isinstance(marker, int) or marker < 0:
        raise MessageError("field 'marker' must be a non-negative integer id")
    family = d.get("family")
    if not isinstance(family, str) or not family:
        raise MessageError("field 'family' must be a non-empty string")
    size = _req(d, "size")
    if not size > 0.0:
        raise MessageError("field 'size' must be positive")
    rvec, tvec = _vec3(d, "rvec"), _vec3(d, "tvec")
    if not tvec[2] > 0.0:
        raise MessageError("field 'tvec' must be in front of the camera (z > 0)")
    cov = _numbers(d, "cov", 36)
    if cov is not None:
        cov = _check_cov6(cov)
    else:
        s = _numbers(d, "sigma", 6)
        if s is not None:
            if min(s) <= 0.0:
                raise MessageError("field 'sigma' must be positive")
            cov = tuple(s[i] ** 2 if i == j else 0.0 for i in range(6) for j in range(6))
    alt = d.get("alt")
    alt_rvec = alt_tvec = alt_px = None
    if alt is not None:
        if not isinstance(alt, dict):
            raise MessageError("field 'alt' must be an object {rvec, tvec}")
        try:
            alt_rvec, alt_tvec = _vec3(alt, "rvec"), _vec3(alt, "tvec")
            alt_px = _opt(alt, "reproj_px")
        except MessageError as exc:
            raise MessageError(f"in 'alt': {exc}") from None
    return MarkerObs(
        _req(d, "t"),
        marker,
        family,
        size,
        rvec,
        tvec,
        _mount(d),
        cov,
        alt_rvec,
        alt_tvec,
        alt_px,
        _opt(d, "reproj_px"),
    )


PARSERS: dict[str, Callable[[dict[str, Any]], Measurement]] = {
    "odom": odom_from_fields,
    "imu_yaw": imu_from_fields,
    "fix": fix_from_fields,
    "truth": truth_from_fields,
    "marker": marker_from_fields,
}


def from_fields(kind: str, d: dict[str, Any]) -> Measurement:
    """Validate a record of a known `kind` (raises MessageError, KeyError for an unknown kind)."""
    return PARSERS[kind](d)


def to_fields(m: Measurement) -> dict[str, Any]:
    """A measurement as plain JSON fields (without `kind`), omitting unset optional fields."""
    if isinstance(m, Odom):
        d: dict[str, Any] = {"t": m.t, "dx": m.dx, "dy": m.dy, "dyaw": m.dyaw}
        if m.sigma is not None:
            d["sigma"] = list(m.sigma)
    elif isinstance(m, ImuYaw):
        d = {"t": m.t, "yaw": m.yaw}
        if m.sigma is not None:
            d["sigma"] = m.sigma
    elif isinstance(m, Fix):
        d = {"t": m.t, "x": m.x, "y": m.y, "yaw": m.yaw}
        if m.cov is not None:
            d["cov"] = list(m.cov)
        for key in ("marker", "family", "range"):
            v = getattr(m, key)
            if v is not None:
                d[key] = v
        if m.alt is not None:
            ax, ay, ayaw = m.alt
            d["alt"] = {"x": ax, "y": ay, "yaw": ayaw}
    elif isinstance(m, Truth):
        d = {"t": m.t, "x": m.x, "y": m.y}
        if m.yaw is not None:
            d["yaw"] = m.yaw
    elif isinstance(m, MarkerObs):
        d = {
            "t": m.t,
            "marker": m.marker,
            "family": m.family,
            "size": m.size,
            "rvec": list(m.rvec),
            "tvec": list(m.tvec),
            "T_base_camera": list(m.T_base_camera),
        }
        if m.cov is not None:
            d["cov"] = list(m.cov)
        if m.alt_rvec is not None and m.alt_tvec is not None:
            d["alt"] = {"rvec": list(m.alt_rvec), "tvec": list(m.alt_tvec)}
            if m.alt_reproj_px is not None:
                d["alt"]["reproj_px"] = m.alt_reproj_px
        if m.reproj_px is not None:
            d["reproj_px"] = m.reproj_px
    else:
        raise TypeError(f"not a measurement: {m!r}")
    return d
