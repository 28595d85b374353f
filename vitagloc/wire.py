"""The Zenoh wire format (docs/wire.md): one versioned UTF-8 JSON message per stream.

Keys are `vitagloc/<robot>/<stream>`. Sensor messages carry the same fields as the log's lines
(without `kind`, which the key gives) plus `"v": 1`. Decoding never raises anything but
`MessageError`, so a receiver can count a bad message and go on.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from vitagloc.messages import (
    ImuYaw,
    Measurement,
    MessageError,
    PoseEstimate,
    check_covariance,
    from_fields,
    odom_of,
    to_fields,
)
from vitagloc.safe_json import parse_object

WIRE_VERSION = 1
STREAM_OF_KIND = {
    "odom": "odom",
    "imu_yaw": "imu",
    "fix": "fix",
    "marker": "marker",
    "truth": "sim/truth",
}
KIND_OF_STREAM = {v: k for k, v in STREAM_OF_KIND.items()}
INPUT_STREAMS = ("odom", "imu", "fix", "marker")
ALIVE = "vitagloc/alive"  # liveliness tokens: vitagloc/alive/<node>/<robot>


def key(robot: str, stream: str) -> str:
    """The key expression of one stream of one robot."""
    return f"vitagloc/{robot}/{stream}"


def alive_key(node: str, robot: str) -> str:
    """The liveliness token of one node (serve, sim, imu, encoders, …) for one robot."""
    return f"{ALIVE}/{node}/{robot}"


def _dumps(d: dict[str, Any]) -> bytes:
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _loads(payload: bytes) -> dict[str, Any]:
    d = parse_object(payload)
    v = d.get("v")
    if v != WIRE_VERSION:
        raise MessageError(
            f"unsupported message version {v!r} (this reader speaks v{WIRE_VERSION})"
        )
    return d


def encode_measurement(m: Measurement) -> bytes:
    """A measurement as the payload of its stream."""
    return _dumps({"v": WIRE_VERSION, **to_fields(m)})


# Odometry and IMU headings as vitagloc's own senders write them (json.dumps, compact, keys in
# this order, every number a float: a JSON number with a fraction or an exponent, which the
# JSON parser reads as float(text) too) are matched and converted directly, a few times
# cheaper than parsing the JSON and validating its fields. Anything else, and any value the
# checks would refuse, takes the general path: the result is the same (tests/test_wire.py).
_F = rb"(-?(?:0|[1-9][0-9]*)(?:\.[0-9]+(?:[eE][-+]?[0-9]+)?|[eE][-+]?[0-9]+))"
_ODOM = re.compile(
    rb'\{"v":%d,"t":%s,"dx":%s,"dy":%s,"dyaw":%s(?:,"sigma":\[%s,%s,%s\])?\}\Z'
    % (WIRE_VERSION, *(_F,) * 7)
)
_IMU = re.compile(rb'\{"v":%d,"t":%s,"yaw":%s(?:,"sigma":%s)?\}\Z' % (WIRE_VERSION, *(_F,) * 3))
_FAST_MAX = 256  # bytes: longer payloads are not of that form anyway


def _decode_canonical(stream: str, payload: bytes) -> Measurement | None:
    """The odometry or IMU heading in a payload of the canonical form, or None (then the
    general path decides, error messages included)."""
    if len(payload) > _FAST_MAX:
        return None
    if stream == "odom":
        match = _ODOM.match(payload)
        if match is None:
            return None
        g = match.groups()
        t, dx, dy, dyaw = float(g[0]), float(g[1]), float(g[2]), float(g[3])
        if not (t - t == 0.0 and dx - dx == 0.0 and dy - dy == 0.0 and dyaw - dyaw == 0.0):
            return None  # a number too large for a float
        if g[4] is None:
            return odom_of(t, dx, dy, dyaw, None)
        s = (float(g[4]), float(g[5]), float(g[6]))
        if not min(s) > 0.0 or not max(s) < math.inf:
            return None
        return odom_of(t, dx, dy, dyaw, s)
    if stream == "imu":
        match = _IMU.match(payload)
        if match is None:
            return None
        g = match.groups()
        t, yaw = float(g[0]), float(g[1])
        if not (t - t == 0.0 and yaw - yaw == 0.0):
            return None
        if g[2] is None:
            return ImuYaw(t, yaw, None)
        sigma = float(g[2])
        if not 0.0 < sigma < math.inf:
            return None
        return ImuYaw(t, yaw, sigma)
    return None


def decode_measurement(stream: str, payload: bytes) -> Measurement:
    """The measurement in a payload received on `stream` (odom, imu, fix, marker, sim/truth)."""
    fast = _decode_canonical(stream, payload)
    if fast is not None:
        return fast
    kind = KIND_OF_STREAM.get(stream)
    if kind is None:
        raise MessageError(f"no measurement is carried on stream '{stream}'")
    return from_fields(kind, _loads(payload))


def encode_pose(p: PoseEstimate) -> bytes:
    """The public pose stream message: {v, t, x, y, yaw, cov: 9 numbers row-major x-y-yaw}."""
    c = p.cov
    if c is not None and len(c) == 9:
        text = _pose_text(p, c)
        if text is not None:
            return text.encode()
    cov = list(c) if c is not None else None
    return _dumps({"v": WIRE_VERSION, "t": p.t, "x": p.x, "y": p.y, "yaw": p.yaw, "cov": cov})


def _pose_text(p: PoseEstimate, c: tuple[float, ...]) -> str | None:
    """What json.dumps writes for a pose whose numbers are all finite floats (their repr), put
    together directly; an off-diagonal entry that is the same float object as its mirror (the
    graph's covariances are made so) is written once. None for anything else: a number that
    is not a float (float.__repr__ refuses it) or not finite ("nan", "inf": the only reprs
    with an "n", which no key here has). tests/test_wire.py pins this to json.dumps."""
    r = float.__repr__
    try:
        c1, c2, c5 = r(c[1]), r(c[2]), r(c[5])
        c3 = c1 if c[3] is c[1] else r(c[3])
        c6 = c2 if c[6] is c[2] else r(c[6])
        c7 = c5 if c[7] is c[5] else r(c[7])
        text = (
            f'{{"v":{WIRE_VERSION},"t":{r(p.t)},"x":{r(p.x)},"y":{r(p.y)},"yaw":{r(p.yaw)},'
            f'"cov":[{r(c[0])},{c1},{c2},{c3},{r(c[4])},{c5},{c6},{c7},{r(c[8])}]}}'
        )
    except TypeError:
        return None
    return None if "n" in text else text


def decode_pose(payload: bytes) -> PoseEstimate:
    """Parse and validate a pose message."""
    d = _loads(payload)
    vals = []
    for k in ("t", "x", "y", "yaw"):
        v = d.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MessageError(f"pose field '{k}' must be a finite number")
        vals.append(float(v))
    cov = d.get("cov")
    if cov is not None:
        if not isinstance(cov, list) or len(cov) != 9:
            raise MessageError("pose field 'cov' must be 9 numbers")
        cov = check_covariance(tuple(float(c) for c in cov))
    return PoseEstimate(vals[0], vals[1], vals[2], vals[3], cov)


def encode_status(fields: dict[str, Any]) -> bytes:
    """A status message: free-form counters and rates of one node, plus `v` and `node`."""
    return _dumps({"v": WIRE_VERSION, **fields})


def decode_status(payload: bytes) -> dict[str, Any]:
    """Parse a status message."""
    return _loads(payload)
