"""What the GTSAM-based methods share: building the factors for steps and fixes, the gate's
prediction, and reading estimates. Backends (iSAM2, fixed-lag, batch) only say how the pending
factors are solved."""

from __future__ import annotations

import contextlib
import math
from abc import abstractmethod
from dataclasses import replace

import gtsam
import numpy as np

from vitagloc.choices import ImuMode
from vitagloc.geometry import rotate_cov, wrap
from vitagloc.graph import pose_cov
from vitagloc.graph.calibration_factors import (
    calibrated_fix_factor,
    calibrated_odom_factor,
    turn_out,
)
from vitagloc.graph.calibration_model import CAMERA_YAW, CalibrationEstimate, corrected_motion
from vitagloc.graph.calibration_track import CAL_PERIOD, CalibrationTrack, heading_terms
from vitagloc.graph.estimator import Estimator, PlacedFix
from vitagloc.graph.factors import (
    fix_prior_factor,
    imu_heading_factor,
    map_cov_to_body,
    odom_factor_cov,
    offset_anchor_factor,
    pose_prior_factor,
    robust,
    robust_fix_prior_factor,
)
from vitagloc.graph.keyframes import KeyStep
from vitagloc.graph.relocalize import FLOOR, INFLATION
from vitagloc.messages import Fix
from vitagloc.planar_pose import PlanarPose

# What a calibration estimate can physically be (scale, scale, rad/s, rad, rad/m), as the robot
# file's `calibration` section allows: beyond, the solver has gone astray and its estimate is
# not used.
CAL_BOUNDS = np.array([0.5, 0.5, 1.0, 0.5, 0.2])
# Fixes remembered with the camera yaw taken out of them, until they are added (or dropped).
TURNED_HELD = 1000
# The heading-offset variable of the absolute IMU mode; pose keys count up from 0.
OFFSET_KEY = gtsam.symbol("o", 0)
# One absolute heading factor a second: the chip's heading errors (steel racks) are correlated
# over metres, so 100 readings a second are not 100 independent ones.
ABSOLUTE_HEADING_PERIOD = 1.0
# The prior a rebuilt solver starts the newest key from, after GTSAM gave up on an update
# (an indeterminate system): the last good estimate, held loosely so that the next fixes decide.
RESTART_SIGMA = (1.0, 1.0, 0.5)  # m, m, rad


class FactorGraphEstimator(Estimator):
    """One Pose2 key per keyframe; odometry and IMU between-factors; fixes as robust priors;
    with calibration, both through the calibration keys (graph/calibration_track.py)."""

    supports_calibration = True
    defers_solving = True

    def _setup(self) -> None:
        self.graph = gtsam.NonlinearFactorGraph()
        self.values = gtsam.Values()
        self.new_times: dict[int, float] = {}
        self._pending: dict[int, PlanarPose] = {}
        self._offset_ready = False
        self._last_heading_t = -float("inf")
        self._kept: dict[int, PlanarPose] = {}  # estimates of keys a rebuilt solver lost
        self._restart_key = 0  # keys before it are not in the solver (since its last rebuild)
        self.cal: CalibrationTrack | None = None
        if self.frames.calibration is not None:
            c = self.robot.calibration
            held = heading_terms(self.robot) if self.options.use_imu else ()
            self.cal = CalibrationTrack(
                c.vector(), self.options.online_calibration or c.online, held
            )
        self._cal_now = self.cal.mean.copy() if self.cal is not None else None
        self._cal_sigma: np.ndarray | None = None
        self._carried = False  # the calibration came from an estimator before this one
        cam = self.robot.camera.T_base_camera
        self._camera_xy = (float(cam[0, 3]), float(cam[1, 3]))
        # Fixes with the camera yaw taken out (by id; the fix is kept so the id stays its own)
        self._turned: dict[int, tuple[Fix, float]] = {}
        self._setup_solver()

    @abstractmethod
    def _setup_solver(self) -> None:
        """Create the solver (called once, at construction)."""

    @abstractmethod
    def _solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, times: dict[int, float]
    ) -> None:
        """Fold new factors, values and key times into the solver (RuntimeError if it fails)."""

    @abstractmethod
    def _reset_solver(self, first_key: int) -> None:
        """A new, empty solver whose first key will be `first_key` (after a failed update)."""

    @abstractmethod
    def _solved_poses(self) -> dict[int, PlanarPose]:
        """Every key the solver still holds, as it estimates them now."""

    def _update(self) -> None:
        guesses = dict(self._pending)
        graph, values, times = self._take_pending()
        if not (graph.size() or values.size()):
            return
        try:
            self._solve(graph, values, times)
        except RuntimeError:  # GTSAM's IndeterminantLinearSystemException and kin
            self.counts["solver_failures"] += 1
            self._kept.update(guesses)  # the failed update's keys keep their dead reckoning
            self._restart()

    def _restart(self) -> None:
        """Rebuild the solver from the newest key's last good estimate with a loose prior: the
        failed update's factors are dropped, the keys before it keep their last estimates in
        the trajectory, and the stream goes on."""
        key = self.last_key
        k0, pose = self._latest
        if self.keys.first <= k0 < key:  # the last estimate is of an older key: move it on
            pose = pose.compose(self._odometry(k0, key))
        self._reanchor(key, pose, np.diag(np.square(RESTART_SIGMA)))
        self.counts["solver_restarts"] += 1

    def _reanchor(self, key: int, pose: PlanarPose, cov: np.ndarray) -> None:
        """A new solver whose first key is `key`, at `pose` with a prior of covariance `cov`
        (map axes); the keys before it keep their last estimates in the trajectory."""
        with contextlib.suppress(RuntimeError):  # a solver that gives nothing: keep nothing
            for k, p in self._solved_poses().items():
                if k < self.keys.first:
                    self.kept.set(k, p)
                else:
                    self._kept[k] = p
        self._read_calibration(covariance=True)
        self._reset_solver(key)
        self._restart_key = key
        self._offset_ready = False
        self._insert(key, pose)
        self.graph.add(self._anchor_factor(key, pose, cov))
        self._start_calibration(key)
        graph, values, times = self._take_pending()
        self._solve(graph, values, times)
        self._unsolved = 0
        self._forget_estimates()

    def _anchor_factor(self, key: int, pose: PlanarPose, cov: np.ndarray) -> gtsam.PriorFactorPose2:
        """The prior a re-anchored solver starts from."""
        return fix_prior_factor(key, *pose, cov)

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        """Re-anchor on a consensus: the newest key keeps its estimate, its covariance inflated
        by the innovation of the newest fix moved to that key, so that the fix decides where
        the robot is and the prediction the consensus refuted does not hold it back."""
        if self.graph.size() or self.values.size():
            self._run_update()
        key = self.last_key
        moved = self._moved_to(group[-1], key)
        pose, cov = self._estimate(key, covariance=True)
        e = np.array([moved.x - pose.x, moved.y - pose.y, wrap(moved.yaw - pose.yaw)])
        if self.consensus.by_jump and self.consensus.jump_effect is not None:
            e = self.consensus.jump_effect  # a jump explains this much of it, the gate the rest
        inflated = INFLATION * np.outer(e, e) + np.diag(np.square(FLOOR))
        self._reanchor(key, pose, inflated + (cov if cov is not None else 0.0))
        self._forget_estimates()
        return moved

    def _refuse(self, key: int) -> str | None:
        if key < self._restart_key:
            return "before_solver_restart"
        return None

    # -------------------------------------------------------------- building
    def _begin(self, key: int, pose: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        self._restart_key = key
        self._insert(key, pose)
        if sigma is not None:
            self.graph.add(pose_prior_factor(key, *pose, sigma))
        self._start_calibration(key)

    # -------------------------------------------------------------- calibration
    def _start_calibration(self, key: int) -> None:
        """A chain of calibration keys from pose `key` on: at the robot file's values, or after
        a rebuilt solver at the last estimate, held by its last marginal (widened to the
        prior's where the solver gave none)."""
        if self.cal is None or self._cal_now is None:
            return
        self.cal.forget_before(key)
        sigma = None
        if (
            (self.cal.index >= 0 or self._carried)
            and self._cal_sigma is not None
            and self.cal.online
        ):
            sigma = [float(v) for v in self._cal_sigma]
        t = self.keys.time(key)
        self.cal.start(t, self._cal_now, sigma, self.graph, self.values, self.new_times)
        self.cal.on_key(key, t, self._cal_now, self.graph, self.values, self.new_times)

    def carry_calibration(self, learnt: CalibrationEstimate | None) -> None:
        if self.cal is None or learnt is None or self.cal.index >= 0:
            return
        self._cal_now = np.array(learnt.vector, dtype=float)
        if learnt.sigma is not None:
            self._cal_sigma = np.array(learnt.sigma, dtype=float)
        self._carried = True

    def _through_calibration(self, fix: Fix) -> Fix:
        if self.cal is None or self._cal_now is None:
            return fix
        yaw = float(self._cal_now[CAMERA_YAW])
        p = turn_out(fix.pose, self._camera_xy, yaw)
        alt = None
        if fix.alt is not None:
            a = turn_out(fix.alt, self._camera_xy, yaw)
            alt = PlanarPose(a.x(), a.y(), a.theta())
        out = replace(fix, x=p.x(), y=p.y(), yaw=p.theta(), alt=alt)
        self._turned[id(out)] = (out, yaw)
        while len(self._turned) > TURNED_HELD:
            del self._turned[next(iter(self._turned))]
        return out

    def _yaw_taken_out(self, fix: Fix) -> float:
        """The camera yaw `_through_calibration` took out of a fix (the newest estimate for a
        fix made from one, e.g. its alternative hypothesis)."""
        held = self._turned.pop(id(fix), None)
        if held is not None and held[0] is fix:
            return held[1]
        return float(self._cal_now[CAMERA_YAW]) if self._cal_now is not None else 0.0

    @abstractmethod
    def _solved_vector(self, key: int) -> np.ndarray:
        """The solver's estimate of a vector key (a calibration)."""

    def _calibrated(self, motion: PlanarPose, g: np.ndarray | None) -> PlanarPose:
        if g is None or self._cal_now is None:
            return motion
        return corrected_motion(motion, g, self._cal_now)

    def _read_calibration(self, covariance: bool = False) -> None:
        """The newest calibration key's estimate (and sigmas) from the solver, if it has it."""
        if self.cal is None or self.cal.index < 0:
            return
        with contextlib.suppress(RuntimeError, IndexError):
            v = np.asarray(self._solved_vector(self.cal.key), dtype=float)
            if not (np.all(np.isfinite(v)) and np.all(np.abs(v) < CAL_BOUNDS)):
                self.counts["calibration_estimates_refused"] += 1  # keep the last sane one
                return
            self._cal_now = v
            if covariance:
                cov = self._solved_cov(self.cal.key)
                if np.all(np.isfinite(cov)):
                    self._cal_sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))

    def calibration(self, covariance: bool = True) -> CalibrationEstimate | None:
        """The calibration as estimated now (None: the run applies none)."""
        if self.cal is None or self._cal_now is None:
            return None
        if self.started and not self._pending:
            self._read_calibration(covariance)
        v = self._cal_now
        s = self._cal_sigma
        return CalibrationEstimate(
            (float(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4])),
            None
            if s is None
            else (float(s[0]), float(s[1]), float(s[2]), float(s[3]), float(s[4])),
            self.cal.online,
        )

    def _insert(self, key: int, pose: PlanarPose) -> None:
        self.values.insert(key, gtsam.Pose2(*pose))
        self.new_times[key] = self.keys.time(key)
        self._pending[key] = pose

    def _add_step(self, key: int, step: KeyStep, guess: PlanarPose) -> None:
        # The IMU's heading change is in the composed increment (graph/keyframes.py).
        if self.cal is not None and step.cal_g is not None and self._cal_now is not None:
            if self.cal.online and self.keys.time(key) - self.cal.t_start >= CAL_PERIOD:
                self._read_calibration()
            ck = self.cal.on_key(
                key, self.keys.time(key), self._cal_now, self.graph, self.values, self.new_times
            )
            self.cal.forget_before(self.keys.first)
            self.graph.add(
                calibrated_odom_factor(key - 1, key, ck, step.motion, step.cal_g, step.cov)
            )
        else:
            self.graph.add(odom_factor_cov(key - 1, key, step.motion, step.cov))
        self._insert(key, guess)
        if (
            step.imu_yaw1 is not None
            and self.options.imu_mode is ImuMode.ABSOLUTE
            and step.t1 - self._last_heading_t >= ABSOLUTE_HEADING_PERIOD
        ):
            self._last_heading_t = step.t1
            self._add_heading(key, step.imu_yaw1, guess[2])
        if self._offset_ready:  # the offset never leaves a fixed-lag window, however short
            self.new_times[OFFSET_KEY] = self.keys.time(key)

    def _add_heading(self, key: int, imu_yaw: float, yaw_guess: float) -> None:
        """Absolute-heading mode (on top of the increments): yaw_key - offset = IMU yaw, with
        one offset estimated along with the poses; it bounds the heading's long-term drift."""
        if not self._offset_ready:
            offset = wrap(yaw_guess - imu_yaw)
            self.values.insert(OFFSET_KEY, gtsam.Pose2(0.0, 0.0, offset))
            self.graph.add(offset_anchor_factor(OFFSET_KEY, offset))
            self._offset_ready = True
        self.graph.add(imu_heading_factor(OFFSET_KEY, key, imu_yaw, self.robot.imu_noise.absolute))

    def _add_fix(self, placed: PlacedFix) -> bool:
        o = self.options
        ck = self.cal.of(placed.key) if self.cal is not None else None
        if ck is not None:
            body = map_cov_to_body(placed.cov, placed.yaw)
            noise = gtsam.noiseModel.Gaussian.Covariance(0.5 * (body + body.T))
            fix = (placed.x, placed.y, placed.yaw)
            self.graph.add(
                calibrated_fix_factor(
                    placed.key,
                    ck,
                    fix,
                    body,
                    self._camera_xy,
                    robust(noise, o.robust, o.robust_k),
                    self._yaw_taken_out(placed.fix),
                )
            )
            return True
        self.graph.add(
            robust_fix_prior_factor(
                placed.key, placed.x, placed.y, placed.yaw, placed.cov, o.robust, o.robust_k
            )
        )
        return True

    def add_factor(self, factor: gtsam.NonlinearFactor) -> None:
        """Add a factor of your own (examples/custom_factor.py). It joins the factors of the next
        update; its keys are key numbers, `last_key` being the newest, which the fixed-lag
        window still holds (with keyframes, a key is made every `keyframe_period` seconds)."""
        self.graph.add(factor)

    def _take_pending(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, dict[int, float]]:
        """Hand the new factors, values and key times to the solver and start afresh."""
        out = (self.graph, self.values, self.new_times)
        self.graph = gtsam.NonlinearFactorGraph()
        self.values = gtsam.Values()
        self.new_times = {}
        self._pending.clear()
        return out

    # -------------------------------------------------------------- reading
    @abstractmethod
    def _solved_pose(self, key: int) -> gtsam.Pose2:
        """The solver's estimate of a key."""

    @abstractmethod
    def _solved_cov(self, key: int) -> np.ndarray:
        """The solver's marginal covariance of a key (body axes)."""

    def _estimate(self, key: int, covariance: bool) -> tuple[PlanarPose, np.ndarray | None]:
        if key in self._pending:
            return self._pending[key], None
        p = self._solved_pose(key)
        pose = PlanarPose(p.x(), p.y(), p.theta())
        if not covariance:
            return pose, None
        cov = self._solved_cov(key)
        if not all(map(math.isfinite, cov.ravel().tolist())):
            # QR solves a system with a direction nothing constrains (a step of a kilometre's
            # sigma) and leaves that direction's covariance NaN: rebuild as after a failure.
            if key != self.last_key:
                return pose, None
            self.counts["solver_failures"] += 1
            self._restart()
            return self._estimate(key, covariance)
        return pose, rotate_cov(cov, pose[2])

    def held(self) -> dict[str, int]:
        return {**super().held(), "kept_before_restart": len(self._kept)}

    def _prediction(self, key: int) -> tuple[PlanarPose, np.ndarray] | None:
        if self._refuse(key) is not None:
            return None
        try:
            if key in self._pending:  # not solved yet: moved on from the newest solved key
                if key <= self.last_key - self._unsolved:
                    return None  # the chain's first key, before its first update
                moved, c = self._composed(key, covariance=True)
                return (moved, pose_cov.as_array(c)) if c is not None else None
            pose, cov = self._estimate(key, covariance=True)
        except RuntimeError:
            return None
        return (pose, cov) if cov is not None else None
