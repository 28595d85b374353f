"""The hostile peer, tried for real: `vitagloc serve` in its own process, a robot, a viewer and
attackers as Zenoh sessions on loopback. On the plain profile every attack works (a forged fix
moves the robot 3 m, a forged pose reaches the viewer, a forged liveliness token is seen);
under the secure profile the same attacks, with a client's and another robot's certificate,
change nothing, and a session without a fleet certificate does not connect at all."""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh
from secure_fleet import make_fleet, session
from waiting import wait_until

from vitagloc.certificates import (
    issue,
    load_certificate,
    load_private_key,
    make_ca,
    write_certificate,
    write_private_key,
)
from vitagloc.config.zenoh_secure import load_secure
from vitagloc.demo import free_port, vitagloc_process, wait_for_line
from vitagloc.errors import UserError
from vitagloc.messages import Fix, ImuYaw, Odom, PoseEstimate
from vitagloc.wire import decode_pose, decode_status, encode_measurement, encode_pose, key

pytestmark = pytest.mark.slow
FORGED_X = 3.0  # where the forged fix puts robot r1 (it is at the origin)
FORGED_POSE_X = 99.0
GHOST = "vitagloc/alive/serve/ghost"  # a liveliness token only a service may hold


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fleet(tmp_path_factory.mktemp("fleet"))


@dataclass
class Service:
    """`vitagloc serve --robot r1` in its own process, plain or with --secure DIR."""

    proc: subprocess.Popen[bytes]
    endpoint: str
    log: Path


def start_service(tmp: Path, secure_dir: Path | None) -> Service:
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # taken as tls/ under --secure
    log = tmp / "serve.log"
    extra = ["--secure", str(secure_dir)] if secure_dir else []
    proc = vitagloc_process(["serve", "--robot", "r1", "--listen", endpoint, *extra], log)
    wait_for_line(log, "ready", proc, 120.0)
    return Service(proc, endpoint, log)


@pytest.fixture(params=["plain", "secure"])
def served(request: pytest.FixtureRequest, fleet: Path, tmp_path: Path) -> Iterator[Service]:
    svc = start_service(tmp_path, fleet / "service" if request.param == "secure" else None)
    yield svc
    svc.proc.terminate()
    svc.proc.wait(timeout=60)


@dataclass
class Viewer:
    """A read-only client following r1's pose stream."""

    session: zenoh.Session
    poses: list[PoseEstimate] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.sub = self.session.declare_subscriber(key("r1", "pose"), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.poses.append(decode_pose(sample.payload.to_bytes()))

    def snapshot(self) -> list[PoseEstimate]:
        with self.lock:
            return list(self.poses)

    def tokens(self) -> set[str]:
        return {str(r.ok.key_expr) for r in self.session.liveliness().get("vitagloc/alive/**")}

    def service_status(self) -> dict[str, Any]:
        for reply in self.session.get(key("r1", "status")):
            if reply.ok is not None:
                return decode_status(reply.ok.payload.to_bytes())
        return {}


def robot_steps(pubs: dict[str, zenoh.Publisher], first: int, last: int) -> None:
    """Robot r1 standing still: odometry and IMU every 10 ms from step `first` to `last`."""
    for k in range(first, last + 1):
        t = k * 0.01
        pubs["odom"].put(encode_measurement(Odom(t, 0.0, 0.0, 0.0)))
        pubs["imu"].put(encode_measurement(ImuYaw(t, 0.0)))


def fix_at(t: float, x: float) -> bytes:
    return encode_measurement(Fix(t, x, 0.0, 0.0, (0.02**2, 0, 0, 0, 0.02**2, 0, 0, 0, 0.01**2)))


def test_forged_fixes_poses_and_tokens(served: Service, fleet: Path) -> None:
    secure = "--secure" in served.proc.args  # type: ignore[operator]  # a list of strings
    node = (lambda name: fleet / name) if secure else (lambda name: None)
    ep = served.endpoint
    robot = session(node("r1"), ep)
    viewer = Viewer(session(node("view"), ep))
    # Under the secure profile: a read-only client and another robot, both with certificates
    # the fleet's CA signed. On the plain one: any session at all.
    attackers = [session(node(n), ep) for n in (("eve", "r2") if secure else ("eve",))]
    held: list[Any] = []
    try:
        pubs = {s: robot.declare_publisher(key("r1", s)) for s in ("odom", "imu", "fix")}
        forged = [
            (a.declare_publisher(key("r1", "fix")), a.declare_publisher(key("r1", "pose")))
            for a in attackers
        ]
        # Every forged message is sent to someone listening: the service subscribes to the
        # attackers' fixes and the viewer to their poses, on both profiles. What differs is
        # whether the receiver keeps what arrives.
        wait_until(
            lambda: (
                all(p.matching_status.matching for p in pubs.values())
                and all(
                    f.matching_status.matching and p.matching_status.matching for f, p in forged
                )
            ),
            what="the service and the viewer to subscribe to every publisher",
        )
        robot_steps(pubs, 1, 30)
        # The service starts a robot from two fixes that agree: the attackers send two, the
        # robot its own two a little later, from where it really is.
        for a, (fix_pub, pose_pub) in zip(attackers, forged, strict=True):
            fix_pub.put(fix_at(0.15, FORGED_X))
            fix_pub.put(fix_at(0.25, FORGED_X))
            pose_pub.put(encode_pose(PoseEstimate(0.30, FORGED_POSE_X, 0.0, 0.0, None)))
            held.append(a.liveliness().declare_token(GHOST))
            list(a.get(key("r1", "status")))  # a round trip behind the fix on the same link
        pubs["fix"].put(fix_at(0.31, 0.0))
        pubs["fix"].put(fix_at(0.41, 0.0))
        robot_steps(pubs, 31, 200)
        # Poses are sent with congestion control DROP (docs/wire.md), so on a loaded machine
        # the very last one may be lost: wait for the stream to have passed t = 1 s instead.
        wait_until(
            lambda: any(p.t >= 1.0 and p.x != FORGED_POSE_X for p in viewer.snapshot()),
            what="r1's pose past t = 1 s",
        )
        wait_until(lambda: "vitagloc/alive/serve/r1" in viewer.tokens(), what="the token")
        if not secure:
            wait_until(lambda: GHOST in viewer.tokens(), what="the forged token")
        poses = viewer.snapshot()
        real = [p for p in poses if p.x != FORGED_POSE_X]
        # The service's status (published once a second) once it counts every odometry step.
        wait_until(
            lambda: viewer.service_status().get("counts", {}).get("rx_odom") == 200,
            what="the service's status to count all 200 odometry steps",
        )
        fixes = viewer.service_status()["counts"]["rx_fix"]
        print(
            f"{'secure' if secure else 'plain'}: first pose x {real[0].x:.3f}, last "
            f"{real[-1].x:.3f}, forged poses seen {len(poses) - len(real)}, fixes at the "
            f"service {fixes}, tokens {sorted(viewer.tokens())}"
        )
        if secure:
            assert fixes == 2  # only the robot's own
            assert all(abs(p.x) < 0.1 for p in real)
            assert len(real) == len(poses)  # no forged pose reached the viewer
            assert viewer.tokens() == {"vitagloc/alive/serve/r1"}
        else:
            assert fixes == 2 + 2 * len(attackers)
            assert abs(real[0].x - FORGED_X) < 0.1  # the forged fixes placed the robot
            assert len(poses) > len(real)  # and the viewer took the forged pose for real
            assert GHOST in viewer.tokens()
    finally:
        for t in held:
            t.undeclare()
        for s in (robot, viewer.session, *attackers):
            s.close()


def _raw_client(endpoint: str, tls: dict[str, Any] | None) -> zenoh.Config:
    """A bare client session's config, made by hand as an outsider would (no vitagloc)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("client"))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if tls is not None:
        cfg.insert_json5("transport/link/tls", json.dumps(tls))
    return cfg


def _cert_files(d: Path) -> dict[str, Any]:
    return {
        "root_ca_certificate": str(d / "ca.pem"),
        "connect_certificate": str(d / "cert.pem"),
        "connect_private_key": str(d / "key.pem"),
        "enable_mtls": True,  # present the certificate
        "verify_name_on_connect": False,
    }


def _write_node(d: Path, ca_dir: Path, cn: str, signer: Path | None, start: dt.datetime) -> Path:
    """A node directory holding a certificate for `cn` valid one day from `start`, signed by
    the CA in `signer` (or a fresh foreign CA), with the fleet's CA beside it."""
    d.mkdir(mode=0o700)
    if signer is not None:
        ca_key, ca_cert = (
            load_private_key(signer / "ca-key.pem"),
            load_certificate(signer / "ca.pem"),
        )
    else:
        ca_key, ca_cert = make_ca("intruder", 30)
    key_, cert = issue(ca_key, ca_cert, cn, days=1, now=start)
    write_private_key(d / "key.pem", key_)
    write_certificate(d / "cert.pem", cert)
    (d / "ca.pem").write_bytes((ca_dir / "ca.pem").read_bytes())
    (d / "fleet.yaml").write_bytes((ca_dir / "fleet.yaml").read_bytes())
    return d


def test_only_fleet_certificates_connect(fleet: Path, tmp_path: Path) -> None:
    svc = start_service(tmp_path, fleet / "service")
    tls_ep = "tls/" + svc.endpoint.removeprefix("tcp/")
    now = dt.datetime.now(dt.UTC)
    expired = _write_node(
        tmp_path / "expired", fleet / "ca", "robot.r1", fleet / "ca", now - dt.timedelta(days=3)
    )
    foreign = _write_node(tmp_path / "foreign", fleet / "ca", "robot.r1", None, now)
    attempts = {
        "plain tcp": _raw_client(svc.endpoint, None),
        "tls, no certificate": _raw_client(
            tls_ep,
            {"root_ca_certificate": str(fleet / "ca" / "ca.pem"), "verify_name_on_connect": False},
        ),
        "expired certificate": _raw_client(tls_ep, _cert_files(expired)),
        "foreign CA": _raw_client(tls_ep, _cert_files(foreign)),
    }
    try:
        for what, cfg in attempts.items():
            with pytest.raises(zenoh.ZError):
                zenoh.open(cfg).close()
                pytest.fail(f"{what}: connected")
        zenoh.open(_raw_client(tls_ep, _cert_files(fleet / "view"))).close()  # the control
        # A node given those directories refuses to start, naming the file and why.
        with pytest.raises(
            UserError, match=r"expired/cert\.pem \(robot\.r1\): certificate expired"
        ):
            load_secure(expired)
        with pytest.raises(UserError, match=r"foreign/cert\.pem \(robot\.r1\): not signed by"):
            load_secure(foreign)
    finally:
        svc.proc.terminate()
        svc.proc.wait(timeout=60)
