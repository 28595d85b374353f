"""The robot side starts without the solver: the CLI's help, the simulator, the camera node and
the drivers run in a process where importing gtsam fails (as on a Pi without vitagloc[server])."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BLOCK_GTSAM = """
import sys
sys.modules["gtsam"] = None  # any `import gtsam` now raises ImportError
from vitagloc.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:  # --help
    code = exc.code
solver = sorted(m for m in sys.modules if m.split(".")[0] == "gtsam")
print("solver modules:", solver if solver != ["gtsam"] or sys.modules["gtsam"] is not None else [])
sys.exit(code)
"""


def run_without_gtsam(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """`vitagloc ARGS` in a fresh interpreter that cannot import gtsam."""
    return subprocess.run(
        [sys.executable, "-c", BLOCK_GTSAM, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


HELP = """
import contextlib, io, sys
sys.modules["gtsam"] = None  # any `import gtsam` now raises ImportError
from vitagloc.cli import main
for argv in (sys.argv[1:][i].split() for i in range(len(sys.argv) - 1)):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main(argv)
        except SystemExit as exc:
            assert exc.code == 0, (argv, exc.code)
    assert "usage: vitagloc" in out.getvalue(), argv
print("solver modules:", sorted(m for m in sys.modules if m.startswith("gtsam.")))
"""


def test_help_needs_no_solver() -> None:
    # Every command's help, in one interpreter that cannot import gtsam: what a Pi without
    # vitagloc[server] shows a newcomer.
    helps = [
        "--help",
        *(
            f"{c} --help"
            for c in ("sim", "camera", "drive", "serve", "record", "replay", "detect", "tag")
        ),
    ]
    out = subprocess.run(
        [sys.executable, "-c", HELP, *helps], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert "solver modules: []" in out.stdout


def test_simulator_writes_a_log_without_the_solver(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    out = run_without_gtsam("sim", "--duration", "3", "--out", str(log))
    assert out.returncode == 0, out.stderr
    assert log.read_text().count('"kind":"odom"') > 100


ROBOT_SIDE = """
import importlib, pkgutil, sys
import vitagloc.drivers, vitagloc.frontends, vitagloc.sim
names = ["vitagloc.nodes.camera_node", "vitagloc.nodes.drive", "vitagloc.jpeg_frames"]
for package in (vitagloc.drivers, vitagloc.frontends, vitagloc.sim):
    names += [m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")]
for name in names:
    importlib.import_module(name)
print(len(names), "modules;", sys.modules.get("gtsam") is not None)
"""


def test_every_robot_side_module_imports_without_the_solver() -> None:
    # Every module of drivers/, frontends/ and sim/ (a new driver included), and the camera node:
    # with gtsam blocked they import; with gtsam installed they still do not import it.
    for block in ("import sys; sys.modules['gtsam'] = None", ""):
        out = subprocess.run(
            [sys.executable, "-c", block + "\n" + ROBOT_SIDE],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        count, _, imported = out.stdout.strip().partition(" modules; ")
        assert int(count) > 30 and imported == "False", out.stdout


@pytest.mark.slow
def test_a_solver_command_says_in_one_line_what_to_install(tmp_path: Path) -> None:
    # Also shows that blocking gtsam really stops the solver side, so the tests above mean it.
    log = tmp_path / "run.jsonl"
    assert run_without_gtsam("sim", "--duration", "2", "--out", str(log)).returncode == 0
    out = run_without_gtsam("replay", str(log), "--out", str(tmp_path / "est.tum"))
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "vitagloc replay: error: this command needs gtsam, which the robot-side install leaves "
        "out: pip install 'vitagloc[server]'"
    ]
