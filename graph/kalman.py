"""The reference's Phase-3 Kalman filter, done faithfully and tuned: the baseline to beat.

State: position (x, y) in map, covariance P (2×2). Time update x_k = x_{k-1} + D_k, where D_k
is the encoder displacement (a chord in the frame the interval starts in) rotated by the
heading — the IMU's yaw plus an offset fixed at the start (from the start pose or the first
fix), or integrated encoder yaw without an IMU. Measurement update from a marker fix's
absolute position: K = P Hᵀ (H P Hᵀ + R)⁻¹ with H = I and R the fix's position covariance.
Tuning, as a careful user of the reference would do: Q carries the encoder noise and the
heading uncertainty's lever arm; a late fix is moved to the present along the filter's own
track; a Mahalanobis gate (2 dof) rejects outliers.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.choices import Method
from vitagloc.geometry import wrap
from vitagloc.graph.estimator import Estimator, PlacedFix
from vitagloc.graph.gate import MahalanobisGate
from vitagloc.graph.keyframes import KeyStep
from vitagloc.graph.relocalize import FLOOR, INFLATION
from vitagloc.planar_pose import PlanarPose

LEVER_STEPS = 30.0


class KalmanFilter(Estimator):
    """Linear KF on position with heading from the IMU."""

    name = Method.KF
    yaw_from_imu = True

    def _setup(self) -> None:
        self._xy: dict[int, np.ndarray] = {}
        self._yaw: dict[int, float] = {}
        self._P: np.ndarray = np.eye(2)
        self._P_hist: dict[int, np.ndarray] = {}
        self._offset: float | None = None
        self._heading_var = 0.0
        # The filter gates a fix on position only, moved to the present (2 dof), in _add_fix;
        # it has no `_prediction`, so the base class's 3-dof gate never runs for it. What the
        # gate refuses goes to the same consensus as the graphs' (the base class's `_judged`).
        self.gate = MahalanobisGate(2, self.options.gate_probability)

    def _begin(self, key: int, pose: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        s = np.asarray(sigma if sigma is not None else self.robot.fix_sigma, dtype=float)
        self._xy = {key: np.array(pose[:2], dtype=float)}
        self._yaw = {key: pose[2]}
        self._P = np.diag(s[:2] ** 2)
        self._P_hist = {key: self._P.copy()}
        self._heading_var = float(s[2] ** 2)

    def _add_step(self, key: int, step: KeyStep, guess: PlanarPose) -> None:
        prev_yaw = self._yaw[key - 1]
        if step.imu_yaw1 is not None:
            if self._offset is None:  # calibrate the IMU to the map once, at the start
                self._offset = wrap(prev_yaw - (step.imu_yaw1 - (step.imu_dyaw or 0.0)))
            yaw = wrap(step.imu_yaw1 + self._offset)
            # The chip's absolute heading does not drift like an integral; it strays by up to
            # `absolute` (steel, magnets), so that is its variance, not a growing sum.
            self._heading_var = self.robot.imu_noise.absolute**2
        else:
            yaw = wrap(prev_yaw + step.dyaw)
            self._heading_var += float(step.cov[2, 2])
        # The encoders' increment is a chord in the frame the interval started in.
        c, s = math.cos(prev_yaw), math.sin(prev_yaw)
        R = np.array([[c, -s], [s, c]])
        D = R @ np.array([step.dx, step.dy])
        mid = prev_yaw + 0.5 * wrap(yaw - prev_yaw)
        perp = np.array([-math.sin(mid), math.cos(mid)])
        # A heading error is systematic over many steps, so its lever arm grows with distance,
        # not with √distance: LEVER_STEPS inflates the per-step term to match (tuned on sims),
        # summed over the odometry steps the interval composes.
        d2 = sum(dx * dx + dy * dy for _, _, dx, dy, _ in step.steps)
        lever = self._heading_var * d2 * LEVER_STEPS
        Q = R @ step.cov[:2, :2] @ R.T + lever * np.outer(perp, perp)
        self._xy[key] = self._xy[key - 1] + D
        self._yaw[key] = yaw
        self._P = self._P + Q
        self._P_hist[key] = self._P.copy()

    def _innovation(self, placed: PlacedFix) -> tuple[np.ndarray, np.ndarray]:
        """The fix moved from its key to the present along the filter's own track: its
        innovation and the innovation's covariance."""
        last = self.last_key
        z = np.array([placed.x, placed.y]) + (self._xy[last] - self._xy[placed.key])
        return z - self._xy[last], self._P + placed.cov[:2, :2]

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        """Inflate P by the innovation of the consensus's newest fix, so that it decides."""
        placed = group[-1]
        innov, _ = self._innovation(placed)
        self._P = self._P + INFLATION * np.outer(innov, innov) + np.diag(np.square(FLOOR[:2]))
        return placed

    def _add_fix(self, placed: PlacedFix) -> bool:
        last = self.last_key
        innov, S = self._innovation(placed)
        if self.gate.enabled:
            chosen = self._judged(placed, self.gate.judge(self.gate.distance2(innov, S)))
            if chosen is None:
                self.counts["fixes_rejected_gate"] += 1
                return False
            innov, S = self._innovation(chosen)
        K = self._P @ np.linalg.inv(S)
        self._xy[last] = self._xy[last] + K @ innov
        self._P = (np.eye(2) - K) @ self._P
        self._P = 0.5 * (self._P + self._P.T)
        self._P_hist[last] = self._P.copy()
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

    def _current(self, key: int) -> PlanarPose | None:
        if key not in self._xy:
            return None
        x, y = self._xy[key]
        return PlanarPose(float(x), float(y), self._yaw[key])

    def _final(self, key: int) -> PlanarPose | None:
        pose = self._current(key)
        for held in (self._xy, self._yaw, self._P_hist):
            held.pop(key, None)
        return pose
