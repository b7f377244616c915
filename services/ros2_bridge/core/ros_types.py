# cyclonedds annotates IDL members in its own type language (t.sequence[...], t.array[...]),
# which is not Python typing: mypy cannot check those annotations.
# mypy: disable-error-code="type-arg, valid-type, assignment"
"""ROS 2 message types as Cyclone DDS IDL structs, with ROS 2's DDS type names.

ROS 2 (rmw_cyclonedds_cpp, rmw_fastrtps_cpp) maps a message ``pkg/msg/Name`` to the DDS type
``pkg::msg::dds_::Name_`` and a topic ``/name`` to the DDS topic ``rt/name``; the payload is
plain CDR (XCDR1, little endian), members in the order of the ``.msg`` file, every struct
*final*. The classes below are written from the ``.msg`` definitions of ROS 2 (Humble to
Jazzy: these messages did not change between them); ROS ``uint8`` is ``uint8`` and ROS
``byte`` is ``octet``, unbounded arrays are sequences, fixed arrays arrays.

``tests/ros2_bridge/test_cdr_bytes.py`` serialises the same samples with these classes and
with ``rosbags`` (built from ROS 2's own ``.msg`` files) and asserts byte-equal payloads.
"""

from dataclasses import dataclass, field

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final

__all__ = [
    "Time_",
    "Duration_",
    "Header_",
    "ColorRGBA_",
    "Vector3_",
    "Point_",
    "Quaternion_",
    "Pose_",
    "PoseWithCovariance_",
    "PoseStamped_",
    "Twist_",
    "TwistWithCovariance_",
    "Transform_",
    "TransformStamped_",
    "Odometry_",
    "Path_",
    "TFMessage_",
    "PointField_",
    "PointCloud2_",
    "Joy_",
    "CompressedImage_",
    "UVCoordinate_",
    "MeshFile_",
    "Marker_",
    "MarkerArray_",
    "KeyValue_",
    "DiagnosticStatus_",
    "Clock_",
    "ROS_NAMES",
]


# ---- builtin_interfaces, std_msgs ----------------------------------------------------------


@dataclass
@final
class Time_(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
@final
class Duration_(IdlStruct, typename="builtin_interfaces.msg.dds_.Duration_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
@final
class Header_(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    stamp: Time_ = field(default_factory=Time_)
    frame_id: str = ""


@dataclass
@final
class ColorRGBA_(IdlStruct, typename="std_msgs.msg.dds_.ColorRGBA_"):
    r: t.float32 = 0.0
    g: t.float32 = 0.0
    b: t.float32 = 0.0
    a: t.float32 = 0.0


# ---- geometry_msgs ---------------------------------------------------------------------------


@dataclass
@final
class Vector3_(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
@final
class Point_(IdlStruct, typename="geometry_msgs.msg.dds_.Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
@final
class Quaternion_(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
@final
class Pose_(IdlStruct, typename="geometry_msgs.msg.dds_.Pose_"):
    position: Point_ = field(default_factory=Point_)
    orientation: Quaternion_ = field(default_factory=Quaternion_)


@dataclass
@final
class PoseWithCovariance_(IdlStruct, typename="geometry_msgs.msg.dds_.PoseWithCovariance_"):
    pose: Pose_ = field(default_factory=Pose_)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@final
class PoseStamped_(IdlStruct, typename="geometry_msgs.msg.dds_.PoseStamped_"):
    header: Header_ = field(default_factory=Header_)
    pose: Pose_ = field(default_factory=Pose_)


@dataclass
@final
class Twist_(IdlStruct, typename="geometry_msgs.msg.dds_.Twist_"):
    linear: Vector3_ = field(default_factory=Vector3_)
    angular: Vector3_ = field(default_factory=Vector3_)


@dataclass
@final
class TwistWithCovariance_(IdlStruct, typename="geometry_msgs.msg.dds_.TwistWithCovariance_"):
    twist: Twist_ = field(default_factory=Twist_)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@final
class Transform_(IdlStruct, typename="geometry_msgs.msg.dds_.Transform_"):
    translation: Vector3_ = field(default_factory=Vector3_)
    rotation: Quaternion_ = field(default_factory=Quaternion_)


@dataclass
@final
class TransformStamped_(IdlStruct, typename="geometry_msgs.msg.dds_.TransformStamped_"):
    header: Header_ = field(default_factory=Header_)
    child_frame_id: str = ""
    transform: Transform_ = field(default_factory=Transform_)


# ---- nav_msgs, tf2_msgs ----------------------------------------------------------------------


@dataclass
@final
class Odometry_(IdlStruct, typename="nav_msgs.msg.dds_.Odometry_"):
    header: Header_ = field(default_factory=Header_)
    child_frame_id: str = ""
    pose: PoseWithCovariance_ = field(default_factory=PoseWithCovariance_)
    twist: TwistWithCovariance_ = field(default_factory=TwistWithCovariance_)


@dataclass
@final
class Path_(IdlStruct, typename="nav_msgs.msg.dds_.Path_"):
    header: Header_ = field(default_factory=Header_)
    poses: t.sequence[PoseStamped_] = field(default_factory=list)


@dataclass
@final
class TFMessage_(IdlStruct, typename="tf2_msgs.msg.dds_.TFMessage_"):
    transforms: t.sequence[TransformStamped_] = field(default_factory=list)


# ---- sensor_msgs -----------------------------------------------------------------------------


@dataclass
@final
class PointField_(IdlStruct, typename="sensor_msgs.msg.dds_.PointField_"):
    name: str = ""
    offset: t.uint32 = 0
    datatype: t.uint8 = 0  # INT8 1, UINT8 2, INT16 3, UINT16 4, INT32 5, UINT32 6, FLOAT32 7, FLOAT64 8
    count: t.uint32 = 0


@dataclass
@final
class PointCloud2_(IdlStruct, typename="sensor_msgs.msg.dds_.PointCloud2_"):
    header: Header_ = field(default_factory=Header_)
    height: t.uint32 = 0
    width: t.uint32 = 0
    fields: t.sequence[PointField_] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: t.uint32 = 0
    row_step: t.uint32 = 0
    data: t.sequence[t.uint8] = field(default_factory=list)
    is_dense: bool = False


@dataclass
@final
class Joy_(IdlStruct, typename="sensor_msgs.msg.dds_.Joy_"):
    header: Header_ = field(default_factory=Header_)
    axes: t.sequence[t.float32] = field(default_factory=list)
    buttons: t.sequence[t.int32] = field(default_factory=list)


@dataclass
@final
class CompressedImage_(IdlStruct, typename="sensor_msgs.msg.dds_.CompressedImage_"):
    header: Header_ = field(default_factory=Header_)
    format: str = ""
    data: t.sequence[t.uint8] = field(default_factory=list)


# ---- visualization_msgs ----------------------------------------------------------------------


@dataclass
@final
class UVCoordinate_(IdlStruct, typename="visualization_msgs.msg.dds_.UVCoordinate_"):
    u: t.float32 = 0.0
    v: t.float32 = 0.0


@dataclass
@final
class MeshFile_(IdlStruct, typename="visualization_msgs.msg.dds_.MeshFile_"):
    filename: str = ""
    data: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
@final
class Marker_(IdlStruct, typename="visualization_msgs.msg.dds_.Marker_"):
    header: Header_ = field(default_factory=Header_)
    ns: str = ""
    id: t.int32 = 0
    type: t.int32 = 0  # ARROW 0, CUBE 1, SPHERE 2, CYLINDER 3, LINE_STRIP 4, LINE_LIST 5, ..., TEXT_VIEW_FACING 9
    action: t.int32 = 0  # ADD 0, DELETE 2, DELETEALL 3
    pose: Pose_ = field(default_factory=Pose_)
    scale: Vector3_ = field(default_factory=Vector3_)
    color: ColorRGBA_ = field(default_factory=ColorRGBA_)
    lifetime: Duration_ = field(default_factory=Duration_)
    frame_locked: bool = False
    points: t.sequence[Point_] = field(default_factory=list)
    colors: t.sequence[ColorRGBA_] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage_ = field(default_factory=CompressedImage_)
    uv_coordinates: t.sequence[UVCoordinate_] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile_ = field(default_factory=MeshFile_)
    mesh_use_embedded_materials: bool = False


@dataclass
@final
class MarkerArray_(IdlStruct, typename="visualization_msgs.msg.dds_.MarkerArray_"):
    markers: t.sequence[Marker_] = field(default_factory=list)


# ---- diagnostic_msgs, rosgraph_msgs ----------------------------------------------------------


@dataclass
@final
class KeyValue_(IdlStruct, typename="diagnostic_msgs.msg.dds_.KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
@final
class DiagnosticStatus_(IdlStruct, typename="diagnostic_msgs.msg.dds_.DiagnosticStatus_"):
    level: t.byte = 0  # OK 0, WARN 1, ERROR 2, STALE 3 (a ROS ``byte``: an octet)
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: t.sequence[KeyValue_] = field(default_factory=list)


@dataclass
@final
class Clock_(IdlStruct, typename="rosgraph_msgs.msg.dds_.Clock_"):
    clock: Time_ = field(default_factory=Time_)


# the ROS 2 name of each type (pkg/msg/Name), for the docs, the tests and rosbags
ROS_NAMES: dict[type, str] = {
    cls: cls.__idl_typename__.replace(".dds_.", ".").replace(".", "/")[:-1]
    for cls in (
        Time_,
        Duration_,
        Header_,
        ColorRGBA_,
        Vector3_,
        Point_,
        Quaternion_,
        Pose_,
        PoseWithCovariance_,
        PoseStamped_,
        Twist_,
        TwistWithCovariance_,
        Transform_,
        TransformStamped_,
        Odometry_,
        Path_,
        TFMessage_,
        PointField_,
        PointCloud2_,
        Joy_,
        CompressedImage_,
        UVCoordinate_,
        MeshFile_,
        Marker_,
        MarkerArray_,
        KeyValue_,
        DiagnosticStatus_,
        Clock_,
    )
}
