"""Received messages decoded straight from their CDR bytes (what a raw subscription gets).

rclpy turns a received ``visualization_msgs/MarkerArray`` into Python objects through every
field's generated constructor — texture, mesh file, UV coordinates and colours included — which
took 152 µs for the camera's five obstacle markers and 64 µs for its four-pose ``nav_msgs/Path``
on this machine, on the planner's critical path each step; and a raw subscription's take costs half the CPU of a
deserialising one even for a 7-joint ``sensor_msgs/JointState`` (45 against 90 µs a message with
rclpy's EventsExecutor, measured here). The nodes read a handful of those
fields, so these decoders read only them, with :mod:`struct`, into light read-only views that
have the same attribute names as the messages (``marker.pose.position.x``,
``path.poses[0].header.stamp.nanosec``): validation and decoding work on either.

The layout is classic CDR (XCDR1, little endian), what rmw_fastrtps writes for these types:
each primitive aligned to its size from the start of the payload, after the 4-byte
encapsulation header; strings are a uint32 length including the terminating NUL. Anything else
(big endian, another encapsulation, a malformed buffer) falls back to rclpy's own
deserialisation, so the result never depends on which decoder ran.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

from rclpy.serialization import deserialize_message

#: Encapsulation header of little-endian classic CDR (representation id 0x0001).
CDR_LE = b"\x00\x01"

_UINT32 = struct.Struct("<I")
_INT32_PAIR = struct.Struct("<iI")
_THREE_INT32 = struct.Struct("<iii")
_SEVEN_DOUBLES = struct.Struct("<7d")
_THREE_DOUBLES = struct.Struct("<3d")


class Stamp(NamedTuple):
    """builtin_interfaces/Time."""

    sec: int
    nanosec: int


class HeaderView(NamedTuple):
    """std_msgs/Header."""

    stamp: Stamp
    frame_id: str


class Vector(NamedTuple):
    """geometry_msgs/Point or Vector3, m."""

    x: float
    y: float
    z: float


class QuaternionView(NamedTuple):
    """geometry_msgs/Quaternion."""

    x: float
    y: float
    z: float
    w: float


class PoseView(NamedTuple):
    """geometry_msgs/Pose."""

    position: Vector
    orientation: QuaternionView


class PoseStampedView(NamedTuple):
    """geometry_msgs/PoseStamped."""

    header: HeaderView
    pose: PoseView


class PathView(NamedTuple):
    """nav_msgs/Path."""

    header: HeaderView
    poses: tuple[PoseStampedView, ...]


class MarkerView(NamedTuple):
    """The fields of visualization_msgs/Marker that obstacle decoding reads."""

    header: HeaderView
    ns: str
    id: int
    type: int
    action: int
    pose: PoseView
    scale: Vector
    points: tuple[Vector, ...]


class MarkerArrayView(NamedTuple):
    """visualization_msgs/MarkerArray."""

    markers: tuple[MarkerView, ...]


class DurationView(NamedTuple):
    """builtin_interfaces/Duration."""

    sec: int
    nanosec: int


class JointStateView(NamedTuple):
    """sensor_msgs/JointState."""

    header: HeaderView
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class TrajectoryPointView(NamedTuple):
    """trajectory_msgs/JointTrajectoryPoint."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start: DurationView


class JointTrajectoryView(NamedTuple):
    """trajectory_msgs/JointTrajectory."""

    header: HeaderView
    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPointView, ...]


class _Reader:
    """Sequential reads from a CDR payload (offsets relative to the payload, after the header)."""

    __slots__ = ("data", "offset")

    def __init__(self, data: bytes) -> None:
        if data[:2] != CDR_LE:
            raise ValueError("not little-endian classic CDR")
        self.data = memoryview(data)[4:]
        self.offset = 0

    def align(self, size: int) -> None:
        self.offset += -self.offset % size

    def uint32(self) -> int:
        self.align(4)
        (value,) = _UINT32.unpack_from(self.data, self.offset)
        self.offset += 4
        return value

    def stamp(self) -> Stamp:
        self.align(4)
        sec, nanosec = _INT32_PAIR.unpack_from(self.data, self.offset)
        self.offset += 8
        return Stamp(sec, nanosec)

    def string(self) -> str:
        length = self.uint32()
        if length == 0 or self.offset + length > len(self.data) or self.data[self.offset + length - 1] != 0:
            raise ValueError("malformed CDR string")
        text = bytes(self.data[self.offset:self.offset + length - 1]).decode("utf-8")
        self.offset += length
        return text

    def header(self) -> HeaderView:
        stamp = self.stamp()
        return HeaderView(stamp, self.string())

    def doubles(self, layout: struct.Struct) -> tuple[float, ...]:
        self.align(8)
        values = layout.unpack_from(self.data, self.offset)
        self.offset += layout.size
        return values

    def pose(self) -> PoseView:
        x, y, z, qx, qy, qz, qw = self.doubles(_SEVEN_DOUBLES)
        return PoseView(Vector(x, y, z), QuaternionView(qx, qy, qz, qw))

    def strings(self) -> tuple[str, ...]:
        return tuple(self.string() for _ in range(self.uint32()))

    def double_sequence(self) -> tuple[float, ...]:
        count = self.uint32()
        if not count:
            return ()
        self.align(8)
        if self.offset + 8 * count > len(self.data):
            raise ValueError("CDR buffer too short")
        values = struct.unpack_from(f"<{count}d", self.data, self.offset)
        self.offset += 8 * count
        return values

    def skip(self, size: int, alignment: int = 1) -> None:
        self.align(alignment)
        self.offset += size
        if self.offset > len(self.data):
            raise ValueError("CDR buffer too short")

    def skip_sequence(self, element_size: int, alignment: int) -> None:
        count = self.uint32()
        if count:
            self.skip(count * element_size, alignment)

    def finish(self) -> None:
        # Bytes may follow the last field: rclpy's serialized buffers can be longer than the
        # message (8 bytes more for a JointState with an effort field, measured); never fewer.
        if self.offset > len(self.data):
            raise ValueError("CDR buffer too short")


def _decode_marker(reader: _Reader) -> MarkerView:
    header = reader.header()
    ns = reader.string()
    reader.align(4)
    marker_id, marker_type, action = _THREE_INT32.unpack_from(reader.data, reader.offset)
    reader.offset += 12
    pose = reader.pose()
    scale = Vector(*reader.doubles(_THREE_DOUBLES))
    reader.skip(16, 4)  # color: 4 float32
    reader.skip(8, 4)  # lifetime: int32 sec, uint32 nanosec
    reader.skip(1)  # frame_locked
    count = reader.uint32()
    if count:
        reader.align(8)
        end = reader.offset + 24 * count
        if end > len(reader.data):
            raise ValueError("CDR buffer too short")
        flat = struct.unpack_from(f"<{3 * count}d", reader.data, reader.offset)
        points = tuple(Vector(flat[i], flat[i + 1], flat[i + 2]) for i in range(0, 3 * count, 3))
        reader.offset = end
    else:
        points = ()
    reader.skip_sequence(16, 4)  # colors: ColorRGBA[]
    reader.string()  # texture_resource
    reader.header()  # texture.header
    reader.string()  # texture.format
    reader.skip_sequence(1, 1)  # texture.data
    reader.skip_sequence(8, 4)  # uv_coordinates: (float32 u, v)[]
    reader.string()  # text
    reader.string()  # mesh_resource
    reader.string()  # mesh_file.filename
    reader.skip_sequence(1, 1)  # mesh_file.data
    reader.skip(1)  # mesh_use_embedded_materials
    return MarkerView(header, ns, marker_id, marker_type, action, pose, scale, points)


def _decode(data: bytes, message_type: Any, parse: Any) -> Any:
    """``parse(reader)`` of the payload, or rclpy's message where the bytes are not
    little-endian classic CDR (or do not parse)."""
    try:
        reader = _Reader(data)
        view = parse(reader)
        reader.finish()
        return view
    except (ValueError, struct.error, UnicodeDecodeError, IndexError):
        return deserialize_message(data, message_type)


def _parse_marker_array(reader: _Reader) -> MarkerArrayView:
    return MarkerArrayView(tuple(_decode_marker(reader) for _ in range(reader.uint32())))


def _parse_path(reader: _Reader) -> PathView:
    header = reader.header()
    poses = []
    for _ in range(reader.uint32()):
        pose_header = reader.header()
        poses.append(PoseStampedView(pose_header, reader.pose()))
    return PathView(header, tuple(poses))


def _parse_joint_state(reader: _Reader) -> JointStateView:
    return JointStateView(reader.header(), reader.strings(), reader.double_sequence(), reader.double_sequence(), reader.double_sequence())


def _parse_joint_trajectory(reader: _Reader) -> JointTrajectoryView:
    header = reader.header()
    names = reader.strings()
    points = []
    for _ in range(reader.uint32()):
        positions, velocities, accelerations, effort = (reader.double_sequence() for _ in range(4))
        points.append(TrajectoryPointView(positions, velocities, accelerations, effort, DurationView(*reader.stamp())))
    return JointTrajectoryView(header, names, tuple(points))


def decode_marker_array(data: bytes, message_type: Any) -> Any:
    """A serialized visualization_msgs/MarkerArray as a :class:`MarkerArrayView`.

    Args:
        data: The CDR bytes (a ``raw=True`` subscription's message).
        message_type: ``visualization_msgs.msg.MarkerArray``, for the fallback.

    Returns:
        The view, or rclpy's message where the bytes are not little-endian classic CDR.
    """
    return _decode(data, message_type, _parse_marker_array)


def decode_path(data: bytes, message_type: Any) -> Any:
    """A serialized nav_msgs/Path as a :class:`PathView` (fallback: rclpy's message)."""
    return _decode(data, message_type, _parse_path)


def decode_joint_state(data: bytes, message_type: Any) -> Any:
    """A serialized sensor_msgs/JointState as a :class:`JointStateView` (fallback: rclpy's message)."""
    return _decode(data, message_type, _parse_joint_state)


def decode_joint_trajectory(data: bytes, message_type: Any) -> Any:
    """A serialized trajectory_msgs/JointTrajectory as a :class:`JointTrajectoryView` (fallback: rclpy's)."""
    return _decode(data, message_type, _parse_joint_trajectory)


def decoder_for(message_type: Any) -> Any:
    """The decoder of ``message_type`` (one of the four above) as ``decode(data)``."""
    decoders = {
        "sensor_msgs/msg/JointState": decode_joint_state,
        "trajectory_msgs/msg/JointTrajectory": decode_joint_trajectory,
        "nav_msgs/msg/Path": decode_path,
        "visualization_msgs/msg/MarkerArray": decode_marker_array,
    }
    name = f"{message_type.__module__.split('.')[0]}/msg/{message_type.__name__}"
    decode = decoders[name]
    return lambda data: decode(data, message_type)


def subscribe(node: Any, message_type: Any, topic: str, callback: Any, qos: Any) -> Any:
    """``node.create_subscription`` taking serialized messages, decoded here for ``callback``."""
    decode = decoder_for(message_type)
    return node.create_subscription(message_type, topic, lambda data: callback(decode(data)), qos, raw=True)
