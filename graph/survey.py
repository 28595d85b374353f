"""Survey: the marker map from one or more drives, every marker a landmark of one graph.

Each drive's odometry (with the IMU's heading changes, composed into keys as the estimator
does) chains its poses; each `marker` observation is a BetweenFactorPose2 from the pose at its
time to the marker's Pose2 (x, y, heading of its face normal). The map frame comes from the
anchors (markers whose pose is known: tight priors) or from a known start pose. GTSAM's iSAM2
builds the estimate key by key (so that a long loop never needs a good guess from dead
reckoning), then Levenberg–Marquardt refines the whole graph, with a Huber kernel on the
observations, and the marginals give each marker's covariance.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import gtsam
import numpy as np

from vitagloc.choices import RobustKernel
from vitagloc.config.marker_map import MarkerSpec
from vitagloc.config.robot import RobotConfig
from vitagloc.geometry import rotate_cov, wrap
from vitagloc.graph.calibration_factors import calibrated_odom_factor
from vitagloc.graph.calibration_model import CalibrationModel
from vitagloc.graph.factors import planar_pose, pose_prior_factor, robust
from vitagloc.graph.keyframes import Keyframer, KeyframeRule, KeyStep, motion_between
from vitagloc.graph.survey_gyro import (
    BIAS_WINDOW,
    bias_prior_factor,
    bias_walk_factor,
    imu_increments,
    offset_walk_factor,
    reading_factor,
    scale_prior_factor,
)
from vitagloc.graph.survey_wheels import wheel_calibration_prior
from vitagloc.graph.timeline import OdomImuSync, Step
from vitagloc.messages import ImuYaw, InitialPose, MarkerObs, Measurement, Odom
from vitagloc.planar_pose import ORIGIN, PlanarPose

MarkerKey = tuple[str, int]  # (family, id)
Observe = Callable[[MarkerObs], tuple[PlanarPose, np.ndarray, float]]
"""An observation as the marker's planar pose in base_link, its 3×3 covariance and its height:
the front end's `marker_in_base` (passed in: the graph does not reach into the front ends)."""

ANCHOR_SIGMA = (1e-3, 1e-3, 1e-3)  # m, m, rad: an anchor's pose is taken as known
START_SIGMA = (1e-3, 1e-3, 1e-3)  # a known start pose defines the map frame
LOOSE_SIGMA = (10.0, 10.0, 1.0)  # a drive's first pose, guessed (looser makes iSAM2 ill-posed)
GATE_M, GATE_RAD = 1.0, 0.5  # an observation this far from its marker's estimate is refused,
GATE_PER_M = 0.02  # plus this fraction of the distance driven since the marker was last seen
GATE_RAD_PER_M = 0.005  # rad per metre driven since (a loop closure after a long dead reckoning)
PROGRESS_KEYS = 2000  # a progress line this often
OBS_FLOOR = 1e-8  # m², rad²: added to an observation's covariance (keeps it invertible)


@dataclass(frozen=True)
class Sighting:
    """One observation placed on a key: the marker's pose seen from the key's pose."""

    key: int  # index into the drive's keys
    marker: MarkerKey
    rel: PlanarPose
    cov: np.ndarray  # 3×3 in the key's body axes
    z: float
    size: float


@dataclass
class Drive:
    """One log made ready for the survey: its keys' odometry and its sightings."""

    steps: list[KeyStep] = field(default_factory=list)  # steps[k]: key k → key k+1
    t0: float | None = None
    sightings: list[Sighting] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)
    imu: list[float | None] = field(default_factory=list)  # imu[k]: heading change, step k

    @property
    def n_keys(self) -> int:
        """How many keys the drive has."""
        return 0 if self.t0 is None else len(self.steps) + 1


def build_drive(
    ms: Iterable[Measurement], robot: RobotConfig, observe: Observe, period: float = 0.2
) -> Drive:
    """Keys every `period` s (sooner on motion) along a log's odometry and at every camera
    frame's odometry step, so that each observation sits on a key of its own time (moving it
    there by the encoders, a drive's worth of key spacing, would blur its bearing, its best
    part, by the encoders' heading error)."""
    sync = OdomImuSync()
    frames = Keyframer(
        KeyframeRule(period, 0.5, 0.3),
        lambda s: s.sigma or robot.odom_noise.sigma(s.dx, s.dy, s.dyaw, s.t1 - s.t0),
        lambda s: s.imu_sigma or robot.imu_noise.sigma(s.t1 - s.t0),
        calibration=CalibrationModel.of(robot),
    )
    drive = Drive()
    measurements = list(ms)
    observations = [m for m in measurements if isinstance(m, MarkerObs)]
    frame_times = sorted({o.t for o in observations if math.isfinite(o.t)}, reverse=True)
    imu = [m for m in measurements if isinstance(m, ImuYaw)]  # own factors (survey_gyro)

    def take(steps: list[Step]) -> None:
        for s in steps:
            if drive.t0 is None:
                drive.t0 = s.t0
                frames.start(s.t0)
            frames.add(s)
            frame = None
            while frame_times and frame_times[-1] <= s.t1:
                frame = frame_times.pop()
            if frame is not None and frame - s.t0 < s.t1 - frame:
                if len(frames.steps) > 1:  # else the newest key is at s.t0 already
                    drive.steps.append(frames.cut(len(frames.steps) - 1))
            elif frame is not None or frames.due():
                drive.steps.append(frames.cut())

    for m in measurements:
        if isinstance(m, Odom):
            take(sync.add_odom(m))
    take(sync.flush())
    if frames.steps:
        drive.steps.append(frames.cut())
    drive.imu = imu_increments(imu, [(s.t0, s.t1) for s in drive.steps])
    drive.counts["observations"] = len(observations)
    _place(drive, observations, observe)
    return drive


def _place(drive: Drive, observations: list[MarkerObs], observe: Observe) -> None:
    """Each observation on the key nearest its time (none outside the drive's keys), moved
    there by the encoders' motion in between (at most one odometry step)."""
    if drive.t0 is None:
        drive.counts["observations_outside_drive"] += len(observations)
        return
    starts = np.array([drive.t0] + [s.t1 for s in drive.steps])
    for obs in observations:
        if not (math.isfinite(obs.t) and starts[0] <= obs.t <= starts[-1]):
            drive.counts["observations_outside_drive"] += 1
            continue
        k = int(np.argmin(np.abs(starts - obs.t)))
        try:
            rel, cov, z = observe(obs)
        except (ValueError, ArithmeticError):
            drive.counts["observations_rejected"] += 1
            continue
        if not (np.all(np.isfinite(cov)) and all(math.isfinite(v) for v in rel)):
            drive.counts["observations_rejected"] += 1
            continue
        if obs.t >= starts[k]:
            moved = (
                ORIGIN
                if k == len(drive.steps)
                else motion_between(drive.steps[k].steps, starts[k], obs.t)
            )
        else:
            moved = motion_between(drive.steps[k - 1].steps, obs.t, starts[k]).inverse()
        cov_local = rotate_cov(cov, -rel.yaw) + OBS_FLOOR * np.eye(3)
        drive.sightings.append(
            Sighting(k, (obs.family, obs.marker), moved.compose(rel), cov_local, z, obs.size)
        )


@dataclass(frozen=True)
class SurveyedMarker:
    """One marker as the survey estimated it: pose, 3×3 covariance in map axes, sightings."""

    spec: MarkerSpec
    cov: np.ndarray
    sightings: int
    anchor: bool


def predicted_rmse(markers: Iterable[SurveyedMarker]) -> float:
    """The position RMSE the survey's own marginal covariances predict (m): sqrt(mean(σx² + σy²))
    over `markers` (the non-anchors); NaN for none. A site reads it to know when a map needs
    another anchor or lap; on simulated drives it is near the measured RMSE."""
    var = [float(m.cov[0, 0] + m.cov[1, 1]) for m in markers]
    return math.sqrt(sum(var) / len(var)) if var else math.nan


@dataclass
class SurveyResult:
    """Every marker the drives saw, and what the survey counted."""

    markers: dict[MarkerKey, SurveyedMarker]
    counts: Counter[str]
    trajectories: list[list[tuple[float, PlanarPose]]]
    wheels: list[tuple[float, ...]] = field(default_factory=list)
    """Each drive's calibration vector as solved (graph/survey_wheels.py: the robot file's
    `calibration` keys, [scale_a, scale_b, gyro_bias, camera_yaw, heading_drift])."""


def _x(drive: int, key: int) -> int:
    return int(gtsam.symbol("x", drive * 10_000_000 + key))


def _b(drive: int, window: int) -> int:
    return int(gtsam.symbol("b", drive * 10_000_000 + window))


def _s(drive: int) -> int:
    return int(gtsam.symbol("s", drive))


def _c(drive: int, key: int) -> int:
    return int(gtsam.symbol("c", drive * 10_000_000 + key))


def _w(drive: int) -> int:
    return int(gtsam.symbol("w", drive))


def _l(index: int) -> int:
    return int(gtsam.symbol("l", index))


def _noise(cov: np.ndarray) -> gtsam.noiseModel.Base:
    return gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov + cov.T))


class _Builder:
    """The survey graph as it grows: every factor for the final solve, iSAM2 for the guess."""

    def __init__(self, anchors: dict[MarkerKey, MarkerSpec], robot: RobotConfig) -> None:
        self.robot = robot
        self.biases: set[int] = set()
        self.readings: dict[int, float] = {}  # offset variable → the IMU reading at its key
        self.anchors = anchors
        self.graph = gtsam.NonlinearFactorGraph()
        params = gtsam.ISAM2Params()
        params.setFactorization("QR")  # a loose first pose beside tight sightings: Cholesky fails
        self.isam = gtsam.ISAM2(params)
        self.index: dict[MarkerKey, int] = {}
        self.seen: Counter[MarkerKey] = Counter()
        self.z: dict[MarkerKey, list[float]] = {}
        self.size: dict[MarkerKey, float] = {}
        self.counts: Counter[str] = Counter()
        self.estimate = gtsam.Values()
        self.pending: dict[MarkerKey, PlanarPose] = {}  # landmarks inserted by this update
        self.travelled = 0.0  # m driven so far, every drive
        self.last_seen: dict[MarkerKey, float] = {}  # `travelled` at each marker's last sighting

    def landmark(self, marker: MarkerKey) -> int:
        return _l(self.index[marker])

    def known(self, marker: MarkerKey) -> PlanarPose | None:
        """The marker's pose if an anchor or already estimated."""
        if marker in self.pending:
            return self.pending[marker]
        if marker in self.index:
            return planar_pose(self.estimate.atPose2(self.landmark(marker)))
        spec = self.anchors.get(marker)
        return None if spec is None else PlanarPose(spec.x, spec.y, spec.yaw)

    def add_drive(
        self, d: int, drive: Drive, start: InitialPose | None, say: Callable[[str], None]
    ) -> None:
        """Add one drive, key by key, each update folded into iSAM2."""
        guess = self._first_guess(drive, start)
        by_key: dict[int, list[Sighting]] = {}
        for s in drive.sightings:
            by_key.setdefault(s.key, []).append(s)
        pose = guess
        for k in range(drive.n_keys):
            if k and k % PROGRESS_KEYS == 0:
                say(f"drive {d + 1}: key {k}/{drive.n_keys}, {len(self.index)} markers")
            g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
            if k == 0:
                sigma = start.sigma if start is not None else LOOSE_SIGMA
                g.add(pose_prior_factor(_x(d, 0), *pose, sigma))
                mean, prior = wheel_calibration_prior(_w(d), self.robot)
                v.insert(_w(d), mean)
                g.add(prior)
            else:
                step = drive.steps[k - 1]
                assert step.cal_g is not None  # build_drive's Keyframer has the calibration
                g.add(
                    calibrated_odom_factor(
                        _x(d, k - 1), _x(d, k), _w(d), step.motion, step.cal_g, step.cov
                    )
                )
                prev = planar_pose(self.estimate.atPose2(_x(d, k - 1)))
                turn = self._gyro(g, v, d, k, drive)
                m = step.motion
                pose = prev.compose(m if turn is None else PlanarPose(m.x, m.y, turn))
                self.travelled += math.hypot(m.x, m.y)
            v.insert(_x(d, k), gtsam.Pose2(*pose))
            for s in by_key.get(k, []):
                self._sighting(g, v, d, s, pose)
            for i in range(g.size()):
                self.graph.add(g.at(i))
            self.isam.update(g, v)
            self.estimate = self.isam.calculateEstimate()
            self.pending.clear()

    def _gyro(
        self, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, d: int, k: int, drive: Drive
    ) -> float | None:
        """The IMU's factors on step k-1 → k: its heading reading at key k, its offset's walk
        from key k-1 with the bias of the step's window (each made when first needed)."""
        turn = drive.imu[k - 1] if k - 1 < len(drive.imu) else None
        if turn is None or drive.t0 is None:
            return None
        step = drive.steps[k - 1]
        window = int((step.t0 - drive.t0) // BIAS_WINDOW)
        for w in range(window + 1):
            key = _b(d, w)
            if key in self.biases:
                continue
            self.biases.add(key)
            v.insert(key, np.zeros(1))
            g.add(
                bias_prior_factor(key)
                if w == 0
                else bias_walk_factor(
                    _b(d, w - 1), key, BIAS_WINDOW, self.robot.imu_noise.bias_walk
                )
            )
        scale = _s(d)
        if scale not in self.biases:
            self.biases.add(scale)
            v.insert(scale, np.zeros(1))
            g.add(scale_prior_factor(scale))
        noise = self.robot.imu_noise
        reading_sigma = noise.white / math.sqrt(2.0)  # an increment's white is two readings'
        c0, c1 = _c(d, k - 1), _c(d, k)
        if c0 not in self.readings:  # the IMU starts (or comes back) here: a free offset
            theta = self.estimate.atPose2(_x(d, k - 1)).theta()
            self.readings[c0] = 0.0
            v.insert(c0, np.array([-theta]))
            g.add(reading_factor(_x(d, k - 1), c0, scale, 0.0, reading_sigma))
            offset = -theta
        else:
            offset = float(self.estimate.atVector(c0)[0])
        self.readings[c1] = self.readings[c0] + turn
        v.insert(c1, np.array([offset]))
        dt = step.t1 - step.t0
        g.add(reading_factor(_x(d, k), c1, scale, self.readings[c1], reading_sigma))
        g.add(offset_walk_factor(c0, c1, _b(d, window), dt, noise.random_walk * math.sqrt(dt)))
        return turn

    def _first_guess(self, drive: Drive, start: InitialPose | None) -> PlanarPose:
        """Where the drive starts: the known start pose, else where its first sighting of a
        known marker puts it, moved back along the odometry."""
        if start is not None:
            return start.pose
        for s in drive.sightings:
            marker = self.known(s.marker)
            if marker is None:
                continue
            at_key = marker.compose(s.rel.inverse())
            back = ORIGIN
            for step in drive.steps[: s.key]:
                back = back.compose(step.motion)
            return at_key.compose(back.inverse())
        self.counts["drives_without_known_marker"] += 1
        return ORIGIN

    def _sighting(
        self, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, d: int, s: Sighting, pose: PlanarPose
    ) -> None:
        seen_at = pose.compose(s.rel)
        known = self.known(s.marker)
        if known is not None and s.marker in self.index:
            since = self.travelled - self.last_seen.get(s.marker, self.travelled)
            dx, dy = seen_at.x - known.x, seen_at.y - known.y
            far = math.hypot(dx, dy) > GATE_M + GATE_PER_M * since
            turned = abs(wrap(seen_at.yaw - known.yaw)) > GATE_RAD + GATE_RAD_PER_M * since
            if far or turned:
                self.counts["sightings_gated"] += 1
                return
        self.last_seen[s.marker] = self.travelled
        if s.marker not in self.index:
            self.index[s.marker] = len(self.index)
            start = known if known is not None else seen_at
            v.insert(self.landmark(s.marker), gtsam.Pose2(*start))
            self.pending[s.marker] = start
            spec = self.anchors.get(s.marker)
            if spec is not None:
                g.add(
                    pose_prior_factor(
                        self.landmark(s.marker), spec.x, spec.y, spec.yaw, ANCHOR_SIGMA
                    )
                )
        noise = robust(_noise(s.cov), RobustKernel.HUBER)
        g.add(
            gtsam.BetweenFactorPose2(
                _x(d, s.key), self.landmark(s.marker), gtsam.Pose2(*s.rel), noise
            )
        )
        self.seen[s.marker] += 1
        self.z.setdefault(s.marker, []).append(s.z)
        self.size[s.marker] = s.size
        self.counts["sightings_used"] += 1


def survey(
    drives: list[Drive],
    anchors: dict[MarkerKey, MarkerSpec],
    robot: RobotConfig,
    start: InitialPose | None = None,
    progress: Callable[[str], None] | None = None,
) -> SurveyResult:
    """Every marker the drives saw, from the anchors' poses (or the first drive's known start
    pose), with its covariance; a ValueError when nothing ties the map frame down."""
    if not anchors and start is None:
        raise ValueError("a survey needs anchors or a known start pose")
    say = progress or (lambda text: None)
    b = _Builder(anchors, robot)
    for d, drive in enumerate(drives):
        b.add_drive(d, drive, start if d == 0 else None, say)
    if anchors and not any(m in b.index for m in anchors):
        raise ValueError("no drive saw an anchor marker")
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setLinearSolverType("MULTIFRONTAL_QR")
    say(f"refining {b.graph.size()} factors (Levenberg–Marquardt)")
    values = gtsam.LevenbergMarquardtOptimizer(b.graph, b.estimate, params).optimize()
    say("covariances (marginals)")
    marginals = gtsam.Marginals(b.graph, values)
    out: dict[MarkerKey, SurveyedMarker] = {}
    for marker, i in sorted(b.index.items()):
        p = planar_pose(values.atPose2(_l(i)))
        cov = rotate_cov(marginals.marginalCovariance(_l(i)), p.yaw)
        family, mid = marker
        z = float(np.median(b.z[marker]))
        cov = 0.5 * (cov + cov.T)
        flat = tuple(float(v) for v in cov.ravel())
        spec = MarkerSpec(mid, p.x, p.y, z, p.yaw, b.size[marker], family, flat)
        out[marker] = SurveyedMarker(spec, cov, b.seen[marker], marker in anchors)
    trajectories = []
    for d, drive in enumerate(drives):
        times = [drive.t0 or 0.0] + [s.t1 for s in drive.steps]
        poses = [planar_pose(values.atPose2(_x(d, k))) for k in range(drive.n_keys)]
        trajectories.append(list(zip(times, poses, strict=True)))
    wheels = [
        tuple(float(x) for x in values.atVector(_w(d)))
        if values.exists(_w(d))
        else robot.calibration.vector()
        for d in range(len(drives))
    ]
    counts = b.counts
    for drive in drives:
        counts.update(drive.counts)
    counts["markers"] = len(out)
    counts["lm_error_final"] = int(b.graph.error(values))
    return SurveyResult(out, counts, trajectories, wheels)
