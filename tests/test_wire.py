"""Wire format: every message round-trips; anything malformed is a MessageError, never a crash."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vitagloc.messages import (
    Fix,
    ImuYaw,
    Measurement,
    MessageError,
    Odom,
    PoseEstimate,
    Truth,
    _opt,
    check_covariance,
    from_fields,
)
from vitagloc.wire import (
    KIND_OF_STREAM,
    STREAM_OF_KIND,
    _loads,
    decode_measurement,
    decode_pose,
    encode_measurement,
    encode_pose,
    key,
)


@pytest.mark.parametrize(
    "m",
    [
        Odom(1.0, 0.01, 0.0, 0.001, (0.001, 0.001, 0.001)),
        ImuYaw(1.0, 0.5),
        Fix(
            1.0,
            2.0,
            3.0,
            -3.0,
            (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4),
            12,
            "vitag",
            2.0,
            (2.1, 3.1, -2.9),
        ),
        Truth(1.0, 2.0, 3.0, 0.1),
    ],
)
def test_round_trip(m: Measurement) -> None:
    stream = STREAM_OF_KIND[m.kind]
    payload = encode_measurement(m)
    assert json.loads(payload)["v"] == 1
    assert decode_measurement(stream, payload) == m


def test_pose_message_shape() -> None:
    p = PoseEstimate(
        3.0, 1.0, 2.0, 0.5, tuple(float(v) for v in [1e-4, 0, 0, 0, 2e-4, 0, 0, 0, 3e-4])
    )
    d = json.loads(encode_pose(p))
    assert set(d) == {"v", "t", "x", "y", "yaw", "cov"} and len(d["cov"]) == 9
    assert decode_pose(encode_pose(p)) == p
    assert key("r1", "pose") == "vitagloc/r1/pose"


@pytest.mark.parametrize(
    ("stream", "payload"),
    [
        ("odom", b"\xff\xfe"),
        ("odom", b"not json"),
        ("odom", b"[1, 2]"),
        ("odom", b'{"t": 1, "dx": 0, "dy": 0, "dyaw": 0}'),  # no version
        ("odom", b'{"v": 2, "t": 1, "dx": 0, "dy": 0, "dyaw": 0}'),
        ("odom", b'{"v": 1, "t": 1, "dx": NaN, "dy": 0, "dyaw": 0}'),
        ("odom", b'{"v": 1, "t": 1, "dx": Infinity, "dy": 0, "dyaw": 0}'),
        ("imu", b'{"v": 1, "t": 1}'),
        ("fix", b'{"v": 1, "t": 1, "x": 0, "y": 0, "yaw": 0, "cov": [1, 2, 3]}'),
        ("fix", b'{"v": 1, "t": 1, "x": 0, "y": 0, "yaw": 0, "marker": "seven"}'),
        ("pose", b'{"v": 1, "t": 1, "x": 0, "y": 0, "yaw": 0}'),
        ("odom", b"[" * 5000),  # Python's parser would end the process with RecursionError
        ("odom", b'{"v": 1, "t": 1, "dx": ' + b"[" * 40 + b"]" * 40 + b"}"),
        ("fix", b'{"v": 1, "pad": "' + b"x" * 70000 + b'"}'),  # over the size limit
    ],
)
def test_malformed_messages_raise_message_error(stream: str, payload: bytes) -> None:
    with pytest.raises(MessageError):
        decode_measurement(stream, payload)


def test_malformed_pose() -> None:
    with pytest.raises(MessageError):
        decode_pose(
            b'{"v": 1, "t": 1, "x": 0, "y": 0, "yaw": 0, "cov": [0, 0, 0, 0, 0, 0, 0, 0, 0]}'
        )


# --- the fast paths, pinned to the plain code they replace -----------------------------------


def _plain_pose(p: PoseEstimate) -> bytes:
    cov = list(p.cov) if p.cov is not None else None
    d = {"v": 1, "t": p.t, "x": p.x, "y": p.y, "yaw": p.yaw, "cov": cov}
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode("utf-8")


def test_pose_messages_are_what_json_dumps_writes() -> None:
    rng = np.random.default_rng(3)
    specials = [0.0, -0.0, 1e-300, -1e300, 5e-324, 1.0, 0.1, 1 / 3, 123456789.123, 1e16]
    for k in range(3000):
        v = [
            specials[i % len(specials)]
            if (k + i) % 5 == 0
            else float(rng.normal() * 10.0 ** (k % 17 - 8))
            for i in range(10)
        ]
        m01, m02, m12 = v[4], v[5], v[6]
        if k % 3 == 0:  # symmetric, mirrors the same objects (as the graph makes them)
            cov: tuple[float, ...] | None = (v[7], m01, m02, m01, v[8], m12, m02, m12, v[9])
        elif k % 3 == 1:  # mirrors equal in value but other objects, or not equal at all
            cov = (v[7], m01, m02, float(str(m01)), v[8], -m12, m02 * 2, m12, v[9])
        else:
            cov = None
        p = PoseEstimate(v[0], v[1], v[2], v[3], cov)
        assert encode_pose(p) == _plain_pose(p)
    # anything but finite floats takes the plain path, with its result or its error
    ints = (1, 0, 0, 0, 1, 0, 0, 0, 1)
    odd = PoseEstimate(1, 2.0, 3.0, 0.5, ints)  # type: ignore[arg-type]  # ints on purpose
    assert encode_pose(odd) == _plain_pose(odd)
    sub = PoseEstimate(*(np.float64(v) for v in (1.5, 2.0, -3.0, 0.5)), (np.float64(0.25),) * 9)
    assert encode_pose(sub) == _plain_pose(sub)  # float subclasses: json.dumps writes their repr
    assert encode_pose(PoseEstimate(1.0, 2.0, 3.0, 0.5)) == _plain_pose(
        PoseEstimate(1.0, 2.0, 3.0, 0.5)
    )
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError):
            encode_pose(PoseEstimate(1.0, bad, 0.0, 0.0, (bad,) * 9))


def _plain_covariance(cov: tuple[float, ...]) -> tuple[float, ...]:
    m = np.array(cov, dtype=float).reshape(3, 3)
    if not np.allclose(m, m.T, rtol=1e-6, atol=1e-12):
        raise MessageError("not symmetric")
    np.linalg.cholesky(m)
    return tuple(float(v) for v in ((m + m.T) / 2.0).ravel())


def test_covariances_are_judged_as_numpy_judges_them() -> None:
    rng = np.random.default_rng(5)
    for k in range(6000):
        a = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-5, 2)
        m = a @ a.T
        if k % 3 == 0:  # slightly asymmetric: near the symmetry tolerance
            m = m + rng.normal(size=(3, 3)) * 10 ** rng.uniform(-12, -5) * abs(m).max()
        if k % 5 == 0:  # near singular, or not positive definite
            m[2, 2] -= rng.uniform(0.0, 2.0) * m[2, 2]
        if k % 11 == 0:
            m[0, 0] = -abs(m[0, 0])
        cov = tuple(float(v) for v in m.ravel())
        try:
            expected: object = _plain_covariance(cov)
        except (MessageError, np.linalg.LinAlgError):
            expected = "refused"
        try:
            got: object = check_covariance(cov)
        except MessageError:
            got = "refused"
        assert got == expected, cov


def _plain_opt(d: dict[str, object], key: str) -> float | None:
    if key not in d or d[key] is None:
        return None
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"field '{key}' must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v):
        raise MessageError(f"field '{key}' is not finite ({v})")
    return v


@pytest.mark.parametrize(
    "value", [1.5, -0.0, 0.0, 3, True, None, "1.0", math.inf, -math.inf, math.nan, [1.0], 10**400]
)
def test_number_fields_are_read_as_before(value: object) -> None:
    d = {"t": value}
    for fields in (d, {}):
        try:
            expected: object = _plain_opt(fields, "t")
        except (MessageError, OverflowError) as exc:
            expected = (type(exc), str(exc))
        try:
            got: object = _opt(fields, "t")
        except (MessageError, OverflowError) as exc:
            got = (type(exc), str(exc))
        assert repr(got) == repr(expected)


def _plain_decode(stream: str, payload: bytes) -> object:
    """What the general path makes of a payload: the measurement, or its error."""
    try:
        return from_fields(KIND_OF_STREAM[stream], _loads(payload))
    except MessageError as exc:
        return ("error", str(exc))


def _decoded(stream: str, payload: bytes) -> object:
    try:
        return decode_measurement(stream, payload)
    except MessageError as exc:
        return ("error", str(exc))


def test_odometry_and_imu_decode_as_the_general_path_does() -> None:
    rng = np.random.default_rng(11)
    values = ["0.0", "-0.0", "1e-05", "1.5E+3", "-2.5e-300", "1e999", "-1e999", "0", "-0", "7"]
    values += ["1.", ".5", "01.5", "+1.0", "NaN", "Infinity", "1e5", "2.0e", '"1.0"', "true"]
    for k in range(4000):
        nums = [
            values[rng.integers(len(values))] if rng.random() < 0.3 else repr(float(rng.normal()))
            for _ in range(7)
        ]
        t, a, b, c, s0, s1, s2 = nums
        odom = f'{{"v":1,"t":{t},"dx":{a},"dy":{b},"dyaw":{c}'
        if k % 2:
            odom += f',"sigma":[{s0},{s1},{s2}]'
        imu = f'{{"v":1,"t":{t},"yaw":{a}'
        if k % 3:
            imu += f',"sigma":{s0}'
        for stream, text in (("odom", odom + "}"), ("imu", imu + "}")):
            payload = text.encode()
            if k % 7 == 0:  # not the canonical form: spaces, another order, another version
                payload = payload.replace(b",", b", ", 1 + k % 3)
            elif k % 11 == 0:
                payload = payload.replace(b'"v":1', b'"v":2')
            got, expected = _decoded(stream, payload), _plain_decode(stream, payload)
            assert got == expected, payload
            assert type(got) is type(expected)
    for m in (Odom(1.0, 0.01, 0.0, 0.001, (0.001, 0.002, 0.003)), ImuYaw(2.0, -3.0, 0.01)):
        payload = encode_measurement(m)
        assert decode_measurement(STREAM_OF_KIND[m.kind], payload) == m


def test_cheap_constructors_make_what_the_dataclasses_make() -> None:
    from dataclasses import FrozenInstanceError, fields

    from vitagloc.messages import odom_of, pose_estimate_of

    # every field set, in order: a field added to either class must be added to its maker
    assert [f.name for f in fields(Odom)] == ["t", "dx", "dy", "dyaw", "sigma"]
    assert [f.name for f in fields(PoseEstimate)] == ["t", "x", "y", "yaw", "cov"]
    sigma = (1e-3, 1e-3, 1e-3)
    assert odom_of(1.0, 0.1, 0.0, 0.01, sigma) == Odom(1.0, 0.1, 0.0, 0.01, sigma)
    cov = (1.0,) * 9
    p = pose_estimate_of(2.0, 1.0, -1.0, 0.5, cov)
    assert p == PoseEstimate(2.0, 1.0, -1.0, 0.5, cov)
    assert hash(p) == hash(PoseEstimate(2.0, 1.0, -1.0, 0.5, cov))
    with pytest.raises(FrozenInstanceError):
        p.x = 3.0  # type: ignore[misc]  # frozen: the assignment must raise
