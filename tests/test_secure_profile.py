"""The secure profile's parts without a network: `vitagloc certs`, the checks a node runs on its
own files, the access rules made from the roles and the roster, and --secure on every node."""

from __future__ import annotations

import datetime as dt
import json
import os
import stat
from pathlib import Path

import pytest
import zenoh
from secure_fleet import make_fleet

from vitagloc.bus import zenoh_config
from vitagloc.certificates import (
    NodeFiles,
    check_node_files,
    issue,
    load_certificate,
    load_private_key,
    make_ca,
    write_certificate,
)
from vitagloc.cli import build_parser, main
from vitagloc.config.fleet_roster import Roster
from vitagloc.config.paths import CONFIG_DIR
from vitagloc.config.yamlio import Node, load_yaml
from vitagloc.config.zenoh_secure import SecureProfile, access_control, load_secure, parse_secure
from vitagloc.errors import UserError
from vitagloc.wire import INPUT_STREAMS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fleet(tmp_path_factory.mktemp("fleet"))


def node_files(d: Path) -> NodeFiles:
    return NodeFiles(d / "cert.pem", d / "key.pem", d / "ca.pem")


def test_certs_writes_what_secure_reads(fleet: Path) -> None:
    for d, cn in (
        ("ca", None),
        ("r1", "robot.r1"),
        ("service", "service"),
        ("view", "client.view"),
    ):
        key_file = fleet / d / ("ca-key.pem" if cn is None else "key.pem")
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        assert stat.S_IMODE((fleet / d).stat().st_mode) == 0o700
        if cn is not None:
            assert check_node_files(node_files(fleet / d)) == cn
    roster = load_yaml(fleet / "ca" / "fleet.yaml")
    assert roster == {
        "service": True,
        "robots": ["r1", "r2"],
        "simulators": ["r1"],
        "clients": ["eve", "view"],
    }


def test_certs_init_never_replaces_a_ca(fleet: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = (fleet / "ca" / "ca-key.pem").read_bytes()
    assert main(["certs", "init", "--out", str(fleet / "ca")]) == 2
    assert "a CA is already there" in capsys.readouterr().err
    assert (fleet / "ca" / "ca-key.pem").read_bytes() == before


def test_rolling_a_certificate_keeps_the_name_and_changes_the_key(
    fleet: Path, tmp_path: Path
) -> None:
    d = tmp_path / "r1"
    args = ["certs", "robot", "r1", "--ca", str(fleet / "ca"), "--out", str(d)]
    assert main(args) == 0
    first = (d / "key.pem").read_bytes()
    assert main(args) == 0
    assert (d / "key.pem").read_bytes() != first
    assert check_node_files(node_files(d)) == "robot.r1"


def test_a_node_refuses_its_own_bad_files_naming_them(fleet: Path, tmp_path: Path) -> None:
    ca_key = load_private_key(fleet / "ca" / "ca-key.pem")
    ca_cert = load_certificate(fleet / "ca" / "ca.pem")
    good = node_files(fleet / "r1")
    old = dt.datetime.now(dt.UTC) - dt.timedelta(days=10)
    _, expired = issue(ca_key, ca_cert, "robot.r1", days=1, now=old)
    write_certificate(tmp_path / "expired.pem", expired)
    with pytest.raises(UserError, match=r"expired\.pem \(robot\.r1\): certificate expired on"):
        check_node_files(NodeFiles(tmp_path / "expired.pem", good.private_key, good.root_ca))
    other_key, other_ca = make_ca("intruder", 10)
    _, foreign = issue(other_key, other_ca, "robot.r1", days=1)
    write_certificate(tmp_path / "foreign.pem", foreign)
    with pytest.raises(UserError, match=r"foreign\.pem \(robot\.r1\): not signed by the fleet CA"):
        check_node_files(NodeFiles(tmp_path / "foreign.pem", good.private_key, good.root_ca))
    with pytest.raises(UserError, match=r"r2/key\.pem: not the key of .*r1/cert\.pem"):
        check_node_files(NodeFiles(good.certificate, fleet / "r2" / "key.pem", good.root_ca))
    loose = tmp_path / "loose.pem"
    loose.write_bytes(good.private_key.read_bytes())
    os.chmod(loose, 0o644)
    with pytest.raises(UserError, match=r"loose\.pem: private key readable by others \(mode 0644"):
        check_node_files(NodeFiles(good.certificate, loose, good.root_ca))
    with pytest.raises(UserError, match=r"missing\.pem: certificate not found"):
        check_node_files(NodeFiles(tmp_path / "missing.pem", good.private_key, good.root_ca))


def test_a_command_with_a_bad_directory_says_so_in_one_line(
    fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    for name in ("cert.pem", "ca.pem", "fleet.yaml"):
        (bad / name).write_bytes((fleet / "r1" / name).read_bytes())
    (bad / "key.pem").write_bytes((fleet / "r1" / "key.pem").read_bytes())
    os.chmod(bad / "key.pem", 0o640)
    assert main(["sim", "--duration", "1", "--secure", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "key.pem: private key readable by others" in err


def _profile() -> SecureProfile:
    return parse_secure(
        Node(load_yaml(CONFIG_DIR / "zenoh" / "secure.yaml"), "secure.yaml").child("secure")
    )


def _allowed(acl: dict, cn: str, message: str) -> set[str]:
    """The key expressions a member with common name `cn` may send of `message` to a node."""
    subjects = {
        s["id"]
        for s in acl["subjects"]
        if "cert_common_names" not in s or cn in s["cert_common_names"]
    }
    rules = {r for p in acl["policies"] if set(p["subjects"]) & subjects for r in p["rules"]}
    return {
        k
        for r in acl["rules"]
        if r["id"] in rules and "ingress" in r["flows"] and message in r["messages"]
        for k in r["key_exprs"]
    }


def test_one_rule_set_per_role() -> None:
    roster = Roster(service=True, robots=("r1", "r2"), simulators=("r1",), clients=("view",))
    acl = access_control(_profile(), roster)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    robot = {
        "vitagloc/r1/odom",
        "vitagloc/r1/imu",
        "vitagloc/r1/fix",
        "vitagloc/r1/marker",
        "vitagloc/r1/camera/**",
        "vitagloc/r1/status",
    }
    assert {f"vitagloc/r1/{s}" for s in INPUT_STREAMS} <= robot  # what the service takes in
    assert _allowed(acl, "robot.r1", "put") == robot
    assert _allowed(acl, "robot.r2", "put") == {k.replace("r1", "r2") for k in robot}
    assert _allowed(acl, "sim.r1", "put") == robot | {"vitagloc/r1/sim/truth"}
    assert _allowed(acl, "service", "put") == {"vitagloc/*/pose", "vitagloc/*/status"}
    assert _allowed(acl, "service", "declare_queryable") == {
        "vitagloc/*/trajectory",
        "vitagloc/*/status",
        "vitagloc/map",
    }
    assert _allowed(acl, "service", "liveliness_token") == {"vitagloc/alive/serve/*"}
    robot_tokens = _allowed(acl, "robot.r1", "liveliness_token")
    assert robot_tokens == {
        f"vitagloc/alive/{n}/r1" for n in ("imu", "encoders", "capture", "camera")
    }
    assert _allowed(acl, "sim.r1", "liveliness_token") == robot_tokens | {"vitagloc/alive/sim/r1"}
    for cn in ("client.view", "client.unknown", "robot.r3"):  # read only; r3 is not in the roster
        for message in ("put", "delete", "declare_queryable", "reply", "liveliness_token"):
            assert _allowed(acl, cn, message) == set(), (cn, message)
        assert _allowed(acl, cn, "declare_subscriber") == {"vitagloc/**"}
        assert _allowed(acl, cn, "query") == {"vitagloc/**"}


def test_zenoh_takes_the_secure_config(fleet: Path) -> None:
    settings = load_secure(fleet / "service")
    cfg = zenoh_config(settings, rendezvous=True)
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tls/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("transport/link/protocols")) == ["tls"]
    assert json.loads(cfg.get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(cfg.get_json("access_control/enabled")) is True
    node = zenoh_config(load_secure(fleet / "r1"), rendezvous=False)
    assert json.loads(node.get_json("listen/endpoints")) == ["tls/127.0.0.1:0"]
    assert json.loads(node.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
    zenoh.open(node).close()  # Zenoh accepts every key (it connects to nobody: no service)


def test_every_node_takes_secure() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    with_zenoh = []
    for name, p in sub.choices.items():  # type: ignore[union-attr]  # the subparsers' action
        options = {o for a in p._actions for o in a.option_strings}
        if "--listen" in options:
            with_zenoh.append(name)
            assert "--secure" in options, name
    assert {"serve", "sim", "camera", "drive", "demo"} <= set(with_zenoh)


def test_the_readme_says_the_plain_profile_lets_anyone_write() -> None:
    text = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert "anyone who can reach the network can publish" in text
    sec = " ".join((ROOT / "docs" / "security.md").read_text(encoding="utf-8").split()).lower()
    assert "a payload carries no proof of its sender" in sec
