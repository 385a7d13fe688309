"""ros2msg schema texts of every message type a session log holds.

The texts follow the ros2msg convention used by ``ros2 bag`` and Foxglove: the
message's own definition, then each dependency after a separator line of
``=`` and a ``MSG: pkg/Type`` line. Standard types use their upstream field
lists so the log replays with ``ros2 bag play``.

:data:`SCHEMA_TEXT` holds the session-log types (the ones
:func:`floorcal.log.mcap_io.write_session` registers and the reader decodes);
:data:`ODOMETRY_SCHEMA_TEXT` the odometry output types (``nav_msgs/Odometry``
and ``tf2_msgs/TFMessage``, ROS 2 Humble/Jazzy field lists, defaults included),
which :mod:`floorcal.log.odom_io` and the stream writer register only when
they write such a message.
"""

from __future__ import annotations

SEPARATOR = "=" * 80

_TIME = """int32 sec
uint32 nanosec"""

_HEADER = """builtin_interfaces/Time stamp
string frame_id"""


def _concatenated(definition: str, *dependencies: tuple[str, str]) -> str:
    """``definition``, then each ``(pkg/Type, text)`` dependency after a separator."""
    lines = [definition]
    for name, text in dependencies:
        lines += [SEPARATOR, f"MSG: {name}", text]
    return "\n".join([*lines, ""])


def _with_header(definition: str) -> str:
    return _concatenated(
        definition, ("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)
    )


JOINT_STATE = "sensor_msgs/msg/JointState"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
COLOUR_SAMPLE = "floorcal_msgs/msg/ColourSample"
FLOOR_CLASS = "floorcal_msgs/msg/FloorClass"

SCHEMA_TEXT: dict[str, str] = {
    JOINT_STATE: _with_header(
        """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort"""
    ),
    LASER_SCAN: _with_header(
        """std_msgs/Header header
float32 angle_min        # start angle of the scan, rad
float32 angle_max        # end angle of the scan, rad
float32 angle_increment  # angular distance between measurements, rad
float32 time_increment   # time between measurements, s
float32 scan_time        # time between scans, s
float32 range_min        # minimum range value, m
float32 range_max        # maximum range value, m
float32[] ranges         # range data, m (values outside [range_min, range_max] are discarded)
float32[] intensities"""
    ),
    COLOUR_SAMPLE: _with_header(
        """std_msgs/Header header
float32 red        # Hz, TCS230 output frequency with the red filter
float32 green      # Hz
float32 blue       # Hz
float32 clear      # Hz, unfiltered photodiodes
bool leds_on       # the module's white LEDs were on during this sample"""
    ),
    FLOOR_CLASS: _with_header(
        """std_msgs/Header header
uint8 class_id     # index into the label list of the model that decided
string label       # floor label, e.g. "carpet1\""""
    ),
}

# Conventional topics (docs/log_format.md); lasers: one topic per laser, any name.
WHEELS_TOPIC = "/wheels"
COLOUR_TOPIC = "/floor/colour"
CLASS_TOPIC = "/floor/class"

SESSION_METADATA = "floorcal.session"
TRUTH_METADATA = "floorcal.truth"


# ---------------------------------------------------------------- odometry output

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

# Field lists of ROS 2 Humble/Jazzy (common_interfaces, geometry2); comments shortened.
_POINT = """float64 x
float64 y
float64 z"""

_QUATERNION = """float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

_POSE = """Point position
Quaternion orientation"""

_POSE_WITH_COVARIANCE = """Pose pose
float64[36] covariance  # row-major 6x6 over (x, y, z, rot X, rot Y, rot Z)"""

_VECTOR3 = """float64 x
float64 y
float64 z"""

_TWIST = """Vector3 linear
Vector3 angular"""

_TWIST_WITH_COVARIANCE = """Twist twist
float64[36] covariance  # row-major 6x6 over (x, y, z, rot X, rot Y, rot Z)"""

_TRANSFORM = """Vector3 translation
Quaternion rotation"""

_TRANSFORM_STAMPED = """std_msgs/Header header     # header.frame_id: the parent frame
string child_frame_id      # the frame this transform places in the parent
Transform transform"""

_HEADER_DEPENDENCIES = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))

ODOMETRY_SCHEMA_TEXT: dict[str, str] = {
    ODOMETRY: _concatenated(
        """std_msgs/Header header                   # header.frame_id: frame of the pose
string child_frame_id                    # frame of the twist
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist""",
        *_HEADER_DEPENDENCIES,
        ("geometry_msgs/PoseWithCovariance", _POSE_WITH_COVARIANCE),
        ("geometry_msgs/Pose", _POSE),
        ("geometry_msgs/Point", _POINT),
        ("geometry_msgs/Quaternion", _QUATERNION),
        ("geometry_msgs/TwistWithCovariance", _TWIST_WITH_COVARIANCE),
        ("geometry_msgs/Twist", _TWIST),
        ("geometry_msgs/Vector3", _VECTOR3),
    ),
    TF_MESSAGE: _concatenated(
        "geometry_msgs/TransformStamped[] transforms",
        ("geometry_msgs/TransformStamped", _TRANSFORM_STAMPED),
        *_HEADER_DEPENDENCIES,
        ("geometry_msgs/Transform", _TRANSFORM),
        ("geometry_msgs/Vector3", _VECTOR3),
        ("geometry_msgs/Quaternion", _QUATERNION),
    ),
}

ODOM_TOPIC = "/odom"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"

# Channel metadata of /tf_static as rosbag2 (Humble) writes it for a tf2_ros
# StaticTransformBroadcaster: keep_last 1, reliable, transient_local, infinite
# durations (RMW_DURATION_INFINITE), automatic liveliness. ``ros2 bag play``
# offers the recorded durability, so late subscribers still get the latched
# transforms. The integer form is read by Humble and, detected by its integer
# history, by Jazzy and later (which write names such as "transient_local").
_INFINITE = "\n    sec: 9223372036\n    nsec: 854775807"
TRANSIENT_LOCAL_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    f"  deadline:{_INFINITE}\n  lifespan:{_INFINITE}\n  liveliness: 1\n"
    f"  liveliness_lease_duration:{_INFINITE}\n  avoid_ros_namespace_conventions: false"
)
TF_STATIC_METADATA: dict[str, str] = {"offered_qos_profiles": TRANSIENT_LOCAL_QOS}
