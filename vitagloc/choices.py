"""The words an option may take, one enum per option, in one place.

Each is a `StrEnum`: its members are the strings users type in flags and YAML files (they
compare equal to them and print as them), so code compares members, never string literals.
"""

from __future__ import annotations

from enum import StrEnum


class Method(StrEnum):
    """An estimation method (`--method` of replay, compare and serve)."""

    ISAM2 = "isam2"
    FIXED_LAG = "fixed-lag"
    BATCH = "batch"
    DR = "dr"
    KF = "kf"


class RobustKernel(StrEnum):
    """The robust kernel on marker-fix priors (`--robust`)."""

    HUBER = "huber"
    CAUCHY = "cauchy"
    NONE = "none"


class ImuMode(StrEnum):
    """How IMU heading enters the graph (`--imu-mode`): increments between steps, or an
    absolute heading with one estimated offset on top of them."""

    INCREMENTS = "increments"
    ABSOLUTE = "absolute"


class KinematicModel(StrEnum):
    """The odometry's wheel layout (robot file `kinematics.model`)."""

    DIFF_DRIVE = "diff_drive"
    DEAD_WHEELS = "dead_wheels"


class PathMode(StrEnum):
    """How a simulated robot moves (scenario `path.mode`)."""

    FOLLOW = "follow"
    ROTATE = "rotate"
    STILL = "still"
    SHUTTLE = "shuttle"


class SimCamera(StrEnum):
    """The simulated camera (`vitagloc sim --camera`): truth-plus-noise fixes, or rendered
    frames read by the real front end."""

    MODEL = "model"
    RENDER = "render"


class ZenohMode(StrEnum):
    """A Zenoh node's mode (Zenoh profile `mode`)."""

    PEER = "peer"
    CLIENT = "client"


class ImuChipModel(StrEnum):
    """Which IMU chip a robot has (robot file `drivers.imu.chip`); AUTO finds it by chip id."""

    AUTO = "auto"
    ICM20948 = "icm20948"
    BNO055 = "bno055"


class HeadingSource(StrEnum):
    """What the IMU driver publishes as yaw (robot file `drivers.imu.heading`): the integrated
    bias-corrected gyro, the chip's own fusion (BNO055), or a tilt-compensated magnetic heading
    (a raw 9-axis chip)."""

    GYRO = "gyro"
    FUSED = "fused"
    MAGNETIC = "magnetic"


class CameraOutput(StrEnum):
    """What the camera driver publishes (robot file `drivers.camera.output`): JPEG frames for a
    camera node elsewhere, or the fixes of the front end run in the same process."""

    JPEG = "jpeg"
    FIXES = "fixes"


class FamilyKind(StrEnum):
    """A marker family's kind: the part of a family string before the colon
    (`vitag`, `aruco:DICT_6X6_250`, `apriltag:36h11`)."""

    VITAG = "vitag"
    ARUCO = "aruco"
    APRILTAG = "apriltag"

    @classmethod
    def of(cls, family: str) -> FamilyKind | None:
        """The kind of a family string, or None if it is none of the three."""
        prefix, colon, rest = family.partition(":")
        try:
            kind = cls(prefix)
        except ValueError:
            return None
        has_dictionary = bool(colon and rest)
        return kind if has_dictionary == (kind is not cls.VITAG) else None


VITAG = FamilyKind.VITAG.value
"""The family string of VITags (they have no dictionary): the default family everywhere."""


class FixesFrom(StrEnum):
    """Where the marker fixes of a log or a stream come from (`--fixes-from`): its `fix`
    lines, its `marker` observations through the map in use, or `auto` (markers when there
    are any and a map, else fixes)."""

    AUTO = "auto"
    FIXES = "fixes"
    MARKERS = "markers"
