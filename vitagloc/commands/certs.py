"""`vitagloc certs`: the fleet's CA and a certificate for each node, for the secure profile."""

from __future__ import annotations

import argparse
from pathlib import Path

from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import AnyPath, Host, Integer, Name, OutputDir, Text
from vitagloc.config.fleet_roster import MEMBER_NAME

DEFAULT_CA = "fleet-ca"
MEMBER = Name(MEMBER_NAME, "a name of 1–48 letters, digits, '_' or '-'")
DAYS = Integer(1, 36500, "a number of days")


def _node_parser(
    certs: argparse._SubParsersAction[argparse.ArgumentParser],
    role: str,
    help_text: str,
    named: bool,
) -> None:
    p = certs.add_parser(role, help=help_text, description=help_text)
    if named:
        p.add_argument(
            "name", type=MEMBER, metavar="NAME", help=f"the {role}'s name (1–48 of A-Z a-z 0-9 _ -)"
        )
    default = (
        f"{role}-tls" if not named else ("NAME-tls" if role == "robot" else f"{role}-NAME-tls")
    )
    p.add_argument(
        "--out",
        type=OutputDir(),
        default=None,
        metavar="DIR",
        help=f"the node's directory, its --secure DIR (default: {default})",
    )
    p.add_argument(
        "--ca",
        type=AnyPath("the fleet CA's directory"),
        default=DEFAULT_CA,
        metavar="DIR",
        help="the fleet CA's directory, from `certs init` (default: %(default)s)",
    )
    p.add_argument(
        "--days", type=DAYS, default=365, metavar="N", help="validity (default: %(default)s)"
    )
    p.add_argument(
        "--host",
        action="append",
        type=Host(),
        default=None,
        metavar="NAME|IP",
        help="a host name or address for the certificate's subjectAltName (repeatable; "
        "default: localhost and 127.0.0.1)",
    )
    p.set_defaults(func=run_issue, role=role)


def register(sub: Subparsers) -> None:
    """Add the `certs` command and its subcommands."""
    p = sub.add_parser(
        "certs",
        help="the fleet's CA and each node's certificate for the secure profile (--secure DIR)",
        description=(
            "Make a fleet CA (init), then a directory per node with its certificate, its "
            "private key (mode 0600), the CA's certificate and the fleet's roster: what "
            "`--secure DIR` reads. The certificate's common name is the node's role and name "
            "(robot.R, sim.R, service, client.NAME), which the access rules go by. Issuing "
            "again into the same directory rolls the node's key. docs/security.md."
        ),
    )
    certs = p.add_subparsers(dest="certs_command", metavar="WHAT", required=True)
    init = certs.add_parser(
        "init",
        help="make the fleet's CA",
        description="Make the fleet's CA: ca.pem, ca-key.pem (0600) and an empty roster.",
    )
    init.add_argument(
        "--out",
        type=OutputDir(),
        default=DEFAULT_CA,
        metavar="DIR",
        help="the CA's directory (default: %(default)s, where the other subcommands look)",
    )
    init.add_argument(
        "--fleet",
        type=Text(),
        default="vitagloc",
        metavar="NAME",
        help="the CA's name (default: %(default)s)",
    )
    init.add_argument(
        "--days", type=DAYS, default=3650, metavar="N", help="validity (default: %(default)s)"
    )
    init.set_defaults(func=run_init)
    _node_parser(certs, "robot", "a robot's certificate: its drivers and its camera node", True)
    _node_parser(certs, "sim", "a simulator's certificate for robot NAME (and its truth)", True)
    _node_parser(certs, "service", "the smoothing service's certificate", False)
    _node_parser(certs, "client", "a read-only client's certificate (dashboards, viewers)", True)


def default_out(role: str, name: str) -> Path:
    """A node's directory when --out is not given: r1-tls, service-tls, client-NAME-tls."""
    if role == "service":
        return Path("service-tls")
    return Path(f"{name}-tls" if role == "robot" else f"{role}-{name}-tls")


def run_init(args: argparse.Namespace) -> int:
    """Make the CA and say where it is."""
    from vitagloc.config.fleet_ca import init_ca

    cert = init_ca(Path(args.out), args.fleet, args.days)
    print(f"fleet CA '{args.fleet}' in {args.out}/ ({cert.name}; keep ca-key.pem off the robots)")
    return 0


def run_issue(args: argparse.Namespace) -> int:
    """Issue one node's directory and say what it holds."""
    from vitagloc.config.fleet_ca import DEFAULT_HOSTS, issue_node
    from vitagloc.config.fleet_roster import check_name

    name = check_name(getattr(args, "name", "") or "", args.role) if args.role != "service" else ""
    out = Path(args.out) if args.out else default_out(args.role, name)
    issued = issue_node(Path(args.ca), out, args.role, name, args.days, args.host or DEFAULT_HOSTS)
    print(
        f"{issued.common_name}: {issued.directory}/ (cert.pem, key.pem, ca.pem, fleet.yaml), "
        f"valid until {issued.not_after:%Y-%m-%d}"
    )
    if issued.joined:
        print(
            f"{issued.common_name} is new in {args.ca}/fleet.yaml: nodes issued before it accept "
            "its writes once they have that file (copy it and restart them)"
        )
    return 0
