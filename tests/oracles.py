"""What several tests check the project against, written here once and independently of
floorcal's own code: the frame codecs of docs/protocol.md (CRC-16/CCITT-FALSE, COBS), the
standard ROS 2 message definitions and their decoders, and onnxruntime's SVM decision with
the margin within which other arithmetic may label a point differently. Also the small
test models those tests share (FLOORS, :func:`with_metadata`).

onnx and onnxruntime (seconds to import) are imported where used: the protocol tests
do not load them.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Final

import numpy as np
from mcap_ros2._dynamic import generate_dynamic

from floorcal.classify.metadata import ModelMetadata, write_metadata
from floorcal.log.schemas import ODOMETRY, TF_MESSAGE

if TYPE_CHECKING:
    import onnx


# ---- docs/protocol.md: CRC-16/CCITT-FALSE and COBS, from their definitions ------------
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(b)
    return bytes(out + bytes([len(block) + 1]) + block)


def cobs_decode(data: bytes) -> bytes:
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        assert code and i + code <= len(data)
        out += data[i + 1 : i + code]
        i += code
        if code != 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


# ---- ROS 2: nav_msgs/Odometry and tf2_msgs/TFMessage as in ROS 2 Humble/Jazzy ---------
# An independent copy of the standard definitions with their dependencies: the messages
# floorcal writes are decoded with these, never with the schema the file carries.
SEP: Final = "=" * 80

_STD_HEADER = """# Standard metadata for higher-level stamped data types.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id"""

_STD_TIME = """int32 sec
uint32 nanosec"""

_STD_QUATERNION = """# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

_STD_VECTOR3 = """# This represents a vector in free space.

float64 x
float64 y
float64 z"""

_STD_HEADER_DEPS = f"""{SEP}
MSG: std_msgs/Header
{_STD_HEADER}
{SEP}
MSG: builtin_interfaces/Time
{_STD_TIME}"""

STANDARD_ODOMETRY: Final = f"""\
# This represents an estimate of a position and velocity in free space.
# Includes the frame id of the pose parent.
std_msgs/Header header

# Frame id the pose points to. The twist is in this coordinate frame.
string child_frame_id

# Estimated pose that is typically relative to a fixed world frame.
geometry_msgs/PoseWithCovariance pose

# Estimated linear and angular velocity relative to child_frame_id.
geometry_msgs/TwistWithCovariance twist
{_STD_HEADER_DEPS}
{SEP}
MSG: geometry_msgs/PoseWithCovariance
# This represents a pose in free space with uncertainty.

Pose pose

# Row-major representation of the 6x6 covariance matrix
# (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)
float64[36] covariance
{SEP}
MSG: geometry_msgs/Pose
# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
{SEP}
MSG: geometry_msgs/Point
# This contains the position of a point in free space
float64 x
float64 y
float64 z
{SEP}
MSG: geometry_msgs/Quaternion
{_STD_QUATERNION}
{SEP}
MSG: geometry_msgs/TwistWithCovariance
# This expresses velocity in free space with uncertainty.

Twist twist

# Row-major representation of the 6x6 covariance matrix
float64[36] covariance
{SEP}
MSG: geometry_msgs/Twist
# This expresses velocity in free space broken into its linear and angular parts.

Vector3  linear
Vector3  angular
{SEP}
MSG: geometry_msgs/Vector3
{_STD_VECTOR3}
"""

STANDARD_TF_MESSAGE: Final = f"""geometry_msgs/TransformStamped[] transforms
{SEP}
MSG: geometry_msgs/TransformStamped
# This expresses a transform from coordinate frame header.frame_id
# to the coordinate frame child_frame_id at the time of header.stamp

# The frame id in the header is used as the reference frame of this transform.
std_msgs/Header header

# The frame id of the child frame to which this transform points.
string child_frame_id

# Translation and rotation in 3-dimensions of child_frame_id from header.frame_id.
Transform transform
{_STD_HEADER_DEPS}
{SEP}
MSG: geometry_msgs/Transform
# This represents the transform between two coordinate frames in free space.

Vector3 translation
Quaternion rotation
{SEP}
MSG: geometry_msgs/Vector3
{_STD_VECTOR3}
{SEP}
MSG: geometry_msgs/Quaternion
{_STD_QUATERNION}
"""

DECODE_ODOMETRY: Final = generate_dynamic(ODOMETRY, STANDARD_ODOMETRY)[ODOMETRY]
DECODE_TF: Final = generate_dynamic(TF_MESSAGE, STANDARD_TF_MESSAGE)[TF_MESSAGE]


# ---- the SVM decision: onnxruntime, and the margin of other arithmetic --------------------
# A point is "near a boundary" when, for some class pair p, |s_p| < MARGIN_EPS * S_p(x),
# where s_p is onnxruntime's pair score and S_p(x) = |rho_p| + sum |coef_m * k_m(x)| over
# the pair's support vectors is the sum of the magnitudes of its terms: float32 rounding
# of the sum (and a 1-2 ulp expf) perturbs s_p by at most about n * 2**-24 * S_p(x),
# ~1e-5 for the ~200 terms of tests/test_svm_c.py's model, and in practice by ~3e-7 (float
# accumulator on the host) or ~4e-7 (the AVR build in simavr). Only near points may be
# labelled differently by arithmetic that is not onnxruntime's own.
MARGIN_EPS: Final = 1e-5
MAX_NEAR_FRACTION: Final = 1e-3  # "next to none": at most 0.1 % of the random points


def ort_labels_and_scores(model: onnx.ModelProto, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """onnxruntime's labels and the SVMClassifier's raw pair scores (its second output)."""
    import onnx
    import onnxruntime as ort

    m = copy.deepcopy(model)
    svm = next(n for n in m.graph.node if n.op_type == "SVMClassifier")
    scores = onnx.helper.make_tensor_value_info(svm.output[1], onnx.TensorProto.FLOAT, None)
    m.graph.output.append(scores)
    sess = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    outs = sess.run([m.graph.output[0].name, svm.output[1]], {m.graph.input[0].name: x})
    return np.asarray(outs[0]), np.asarray(outs[1], dtype=np.float32)


def pair_scale(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    """S_p(x) = |rho_p| + sum over the pair's support vectors of |coef * k(x)|, (n, pairs).

    The float rounding error of s_p (and of avr-libc's expf) is proportional to it.
    """
    from floorcal.classify.svm_params import read_svm_params

    p = read_svm_params(model)
    z = (x.astype(np.float64) - p.scaler_offset) * p.scaler_scale
    d2 = ((z[:, None, :] - p.support_vectors[None, :, :].astype(np.float64)) ** 2).sum(axis=2)
    k = np.exp(-float(p.gamma) * d2)  # (n, n_vectors)
    starts = np.concatenate([[0], np.cumsum(p.vectors_per_class)])
    cols = []
    for i in range(p.n_classes - 1):
        for j in range(i + 1, p.n_classes):
            si, sj = slice(starts[i], starts[i + 1]), slice(starts[j], starts[j + 1])
            cols.append(
                k[:, si] @ np.abs(p.coefficients[j - 1, si])
                + k[:, sj] @ np.abs(p.coefficients[i, sj])
            )
    return np.abs(p.rho.astype(np.float64)) + np.stack(cols, axis=1)


def near_boundary(scores: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """(n,) True where a pair score is within MARGIN_EPS of its scale (see above)."""
    return (np.abs(scores.astype(np.float64)) < MARGIN_EPS * scale).any(axis=1)


# ---- the tests' models -----------------------------------------------------------------
FLOORS: Final = ["Carpet 1", "Lino", "Carpet 2", "Marble", "Carpet 3", "Blue Rubber"]


def with_metadata(model: onnx.ModelProto, labels: list[str]) -> onnx.ModelProto:
    """``model`` with the floorcal metadata of a three-feature (rgb) model, 25 / 80 filter."""
    write_metadata(model, ModelMetadata(tuple(labels), "rgb", 25, 80), "test model")
    return model
