"""TUM trajectory files (`t x y z qx qy qz qw`), the format evo and most tools read."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from vitagloc.errors import UserError
from vitagloc.geometry import quaternion_to_yaw, yaw_to_quaternion
from vitagloc.messages import PoseEstimate, Truth


def write_tum(path: str | Path, poses: Iterable[PoseEstimate]) -> int:
    """Write poses as TUM lines (z = 0, quaternion from yaw); return how many."""
    n = 0
    try:
        with Path(path).open("w", encoding="utf-8") as fh:
            for p in poses:
                qx, qy, qz, qw = yaw_to_quaternion(p.yaw)
                fh.write(
                    f"{p.t:.6f} {p.x:.6f} {p.y:.6f} 0.000000 {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}\n"
                )
                n += 1
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    return n


def truth_as_poses(truth: Iterable[Truth]) -> list[PoseEstimate]:
    """Truth samples as poses for `write_tum` (a sample without heading gets yaw 0)."""
    return [PoseEstimate(m.t, m.x, m.y, 0.0 if m.yaw is None else m.yaw) for m in truth]


def read_tum(path: str | Path) -> list[PoseEstimate]:
    """Read a TUM file (comments and blank lines skipped); a malformed line is a UserError."""
    out = []
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    for n, line in enumerate(lines, start=1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise UserError(f"{path}:{n}: expected 8 numbers (t x y z qx qy qz qw)")
        t, x, y, _z, qx, qy, qz, qw = (float(v) for v in parts)
        out.append(PoseEstimate(t, x, y, quaternion_to_yaw(qx, qy, qz, qw)))
    return out
