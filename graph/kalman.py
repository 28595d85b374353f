"""The reference's Phase-3 Kalman filter, done faithfully and tuned: the baseline to beat.

State: position (x, y) in map, covariance P (2×2). Time update x_k = x_{k-1} + D_k, where D_k
is the encoder displacement rotated by the heading — the IMU's yaw plus an offset fixed at the
start (from the start pose or the first fix), or integrated encoder yaw without an IMU.
Measurement update from a marker fix's absolute position: K = P Hᵀ (H P Hᵀ + R)⁻¹ with H = I
and R the fix's position covariance. Tuning, as a careful user of the reference would do: Q
carries the encoder noise and the heading uncertainty's lever arm; a late fix is moved to the
present along the filter's own track; a Mahalanobis gate (2 dof) rejects outliers.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.choices import Method
from vitagloc.geometry import wrap
from vitagloc.graph.estimator import Estimator, PlacedFix
from vitagloc.graph.gate import MahalanobisGate
from vitagloc.graph.relocalize import FLOOR, INFLATION
from vitagloc.graph.timeline import Step
from vitagloc.messages import PoseEstimate
from vitagloc.planar_pose import PlanarPose

LEVER_STEPS = 30.0


class KalmanFilter(Estimator):
    """Linear KF on position with heading from the IMU."""

    name = Method.KF

    def _setup(self) -> None:
        self._xy: list[np.ndarray] = []
        self._yaw: list[float] = []
        self._P: np.ndarray = np.eye(2)
        self._P_hist: list[np.ndarray] = []
        self._offset: float | None = None
        self._heading_var = 0.0
        # The filter gates a fix on position only, moved to the present (2 dof), in _add_fix;
        # it has no `_prediction`, so the base class's 3-dof gate never runs for it. What the
        # gate refuses goes to the same consensus as the graphs' (the base class's `_judged`).
        self.gate = MahalanobisGate(2, self.options.gate_probability)

    def _begin(self, pose0: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        s = np.asarray(sigma if sigma is not None else self.robot.fix_sigma, dtype=float)
        self._xy = [np.array(pose0[:2], dtype=float)]
        self._yaw = [pose0[2]]
        self._P = np.diag(s[:2] ** 2)
        self._P_hist = [self._P.copy()]
        self._heading_var = float(s[2] ** 2)

    def _add_step(self, key: int, step: Step, guess: PlanarPose) -> None:
        prev_yaw = self._yaw[-1]
        if step.imu_yaw1 is not None:
            if self._offset is None:  # calibrate the IMU to the map once, at the start
                self._offset = wrap(prev_yaw - (step.imu_yaw1 - (step.imu_dyaw or 0.0)))
            yaw = wrap(step.imu_yaw1 + self._offset)
            # The chip's absolute heading does not drift like an integral; it strays by up to
            # `absolute` (steel, magnets), so that is its variance, not a growing sum.
            self._heading_var = self.robot.imu_noise.absolute**2
        else:
            yaw = wrap(prev_yaw + step.dyaw)
            self._heading_var += self._odom_sigma(step)[2] ** 2
        mid = prev_yaw + 0.5 * wrap(yaw - prev_yaw)
        c, s = math.cos(mid), math.sin(mid)
        R = np.array([[c, -s], [s, c]])
        D = R @ np.array([step.dx, step.dy])
        sx, sy, _ = step.sigma or self._odom_sigma(step)
        d = math.hypot(step.dx, step.dy)
        perp = R @ np.array([0.0, 1.0])
        # A heading error is systematic over many steps, so its lever arm grows with distance,
        # not with √distance: LEVER_STEPS inflates the per-step term to match (tuned on sims).
        lever = self._heading_var * d * d * LEVER_STEPS
        Q = R @ np.diag([sx**2, sy**2]) @ R.T + lever * np.outer(perp, perp)
        self._xy.append(self._xy[-1] + D)
        self._yaw.append(yaw)
        self._P = self._P + Q
        self._P_hist.append(self._P.copy())

    def _odom_sigma(self, step: Step) -> tuple[float, float, float]:
        """The robot file's sigma of an odometry step (the same model the graphs use)."""
        return self.robot.odom_noise.sigma(step.dx, step.dy, step.dyaw, step.t1 - step.t0)

    def _innovation(self, placed: PlacedFix) -> tuple[np.ndarray, np.ndarray]:
        """The fix moved from its key to the present along the filter's own track: its
        innovation and the innovation's covariance."""
        z = np.array([placed.x, placed.y]) + (self._xy[-1] - self._xy[placed.key])
        return z - self._xy[-1], self._P + placed.cov[:2, :2]

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        """Inflate P by the innovation of the consensus's newest fix, so that it decides."""
        placed = group[-1]
        innov, _ = self._innovation(placed)
        self._P = self._P + INFLATION * np.outer(innov, innov) + np.diag(np.square(FLOOR[:2]))
        return placed

    def _add_fix(self, placed: PlacedFix) -> bool:
        innov, S = self._innovation(placed)
        if self.gate.enabled:
            chosen = self._judged(placed, self.gate.judge(self.gate.distance2(innov, S)))
            if chosen is None:
                self.counts["fixes_rejected_gate"] += 1
                return False
            innov, S = self._innovation(chosen)
        K = self._P @ np.linalg.inv(S)
        self._xy[-1] = self._xy[-1] + K @ innov
        self._P = (np.eye(2) - K) @ self._P
        self._P = 0.5 * (self._P + self._P.T)
        self._P_hist[-1] = self._P.copy()
        return True

    def _update(self) -> None:
        return None

    def _estimate(self, key: int, covariance: bool) -> tuple[PlanarPose, np.ndarray | None]:
        x, y = self._xy[key]
        pose = PlanarPose(float(x), float(y), self._yaw[key])
        if not covariance:
            return pose, None
        cov = np.zeros((3, 3))
        cov[:2, :2] = self._P_hist[key]
        cov[2, 2] = self._heading_var
        return pose, cov

    def trajectory(self) -> list[PoseEstimate]:
        return [
            PoseEstimate(t, float(p[0]), float(p[1]), yaw)
            for t, p, yaw in zip(self.key_times, self._xy, self._yaw, strict=True)
        ]
