"""How the calibration moves an odometry increment: per step, the derivative of the encoder
increment and of the IMU's heading change with respect to the calibration vector
(graph/calibration_factors.py), composed over a keyframe's steps the way their covariance is.

Differential drive: a scale on the travel and one on the encoders' turn (per axis of the
increment rather than per wheel: a wheel-base error and the wheels' slip in turns look like a
turn scale, and left/right scales would take them in as a difference that is not there), and
a heading drift per metre of travel: the two wheels' diameters differ (UMBmark's type-A error,
E_d), so a drive the encoders count as straight curves, or one that is straight is counted
as a curve. The turn scale applies only to steps turning faster than the odometry noise's
`turn_deadband`: on a straight the counted turn is that drift (or the wheels' noise), and a
turn scale on it would be the heading drift again, which the few turns could not tell apart;
nor to a step that skidded (graph/skid_watch.py), whose counted turn did not happen.
Dead wheels: the x and y wheels scale their own axis; the encoders' heading is the IMU's, so
the gyro bias is in it too. The gyro bias takes bias·dt off every IMU heading change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vitagloc.choices import KinematicModel
from vitagloc.config.robot import RobotConfig
from vitagloc.graph.timeline import Step
from vitagloc.planar_pose import PlanarPose

CAL_DIM = 5
"""The calibration vector: [scale_a, scale_b, gyro_bias, camera_yaw, heading_drift]
(calibration_factors)."""
SCALE_A, SCALE_B, GYRO_BIAS, CAMERA_YAW, HEADING_DRIFT = range(CAL_DIM)


@dataclass(frozen=True)
class CalibrationModel:
    """What a robot's kinematics make of a scale error and a gyro bias."""

    dead_wheels: bool
    turn_deadband: float = 0.0
    """rad/s: a step turning slower than this is not scaled by the turn scale."""

    @classmethod
    def of(cls, robot: RobotConfig) -> CalibrationModel:
        """The model of a robot file's kinematics."""
        k = robot.kinematics
        return cls(k.model is KinematicModel.DEAD_WHEELS, robot.odom_noise.turn_deadband)

    def encoder_derivative(self, s: Step) -> np.ndarray:
        """d(dx, dy, dyaw)/dc of one step's encoder increment (3 × CAL_DIM)."""
        d = np.zeros((3, CAL_DIM))
        if self.dead_wheels:
            d[0, SCALE_A] = s.dx
            d[1, SCALE_B] = s.dy
            d[2, GYRO_BIAS] = -(s.t1 - s.t0)
            return d
        d[0, SCALE_A] = s.dx
        d[1, SCALE_A] = s.dy
        if not s.skid and abs(s.dyaw) > self.turn_deadband * max(s.t1 - s.t0, 0.0):
            d[2, SCALE_B] = s.dyaw  # a skid's counted turn is not the turn scale's doing
        d[2, HEADING_DRIFT] = s.dx
        return d

    def step_derivative(self, s: Step, fused: PlanarPose, imu_gain: float | None) -> np.ndarray:
        """d(step)/dc in the tangent space at the step's end: the encoder increment's, its
        heading fused with the IMU's by `imu_gain` (the weight of the IMU; None: no IMU)."""
        d = self.encoder_derivative(s)
        if imu_gain is not None:
            dimu = np.zeros(CAL_DIM)
            dimu[GYRO_BIAS] = -(s.t1 - s.t0)
            d[2] = d[2] + imu_gain * (dimu - d[2])
        co, si = math.cos(fused.yaw), math.sin(fused.yaw)
        out = d.copy()
        out[0] = co * d[0] + si * d[1]  # R(-yaw): the coordinates' change in the end frame
        out[1] = -si * d[0] + co * d[1]
        return out


def compose_derivative(g: np.ndarray, step: PlanarPose, g_step: np.ndarray) -> np.ndarray:
    """d(a∘b)/dc from d(a)/dc and d(b)/dc (tangent spaces at each end): Ad(b⁻¹)·Ga + Gb."""
    inv = step.inverse()
    co, si = math.cos(inv.yaw), math.sin(inv.yaw)
    ad = np.array([[co, -si, inv.y], [si, co, -inv.x], [0.0, 0.0, 1.0]])
    out: np.ndarray = ad @ g + g_step
    return out


def corrected_motion(motion: PlanarPose, g: np.ndarray, c: np.ndarray) -> PlanarPose:
    """The odometry's motion as the calibration `c` corrects it, Z∘Exp(G·c) with G = `g` its
    derivative: to first order the true motion, as the calibrated odometry factor reads it."""
    vx, vy, w = (float(v) for v in np.asarray(g).reshape(3, CAL_DIM) @ c)
    if abs(w) < 1e-9:
        dx, dy = vx, vy
    else:
        si, one_co = math.sin(w), 1.0 - math.cos(w)
        dx, dy = (si * vx - one_co * vy) / w, (one_co * vx + si * vy) / w
    return motion.compose(PlanarPose(dx, dy, w))


def no_derivative() -> np.ndarray:
    """d/dc of no motion."""
    return np.zeros((3, CAL_DIM))


@dataclass(frozen=True)
class CalibrationEstimate:
    """The calibration now: the vector and the sigma of each component (None: not solved)."""

    vector: tuple[float, float, float, float, float]
    sigma: tuple[float, float, float, float, float] | None
    online: bool

    def as_dict(self) -> dict[str, object]:
        """As the service status and `calibrate online` report it (the robot file's keys)."""
        v = self.vector
        out: dict[str, object] = {
            "online": self.online,
            "wheel_scale": [v[0], v[1]],
            "gyro_bias": v[2],
            "camera_yaw": v[3],
            "heading_drift": v[4],
        }
        if self.sigma is not None:
            out["sigma"] = list(self.sigma)
        return out
