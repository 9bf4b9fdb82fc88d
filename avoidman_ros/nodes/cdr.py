"""Messages decoded straight from their CDR bytes (what a raw subscription gets), and encoded.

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
from collections.abc import Sequence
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


# Encoding -----------------------------------------------------------------------------------
# The nodes' hot messages are written here as bytes and published serialized (rclpy's
# ``publish(bytes)``): rclpy would otherwise build the Python message, convert it to C and
# serialise it, 60 µs for the camera's target path alone. Same layout as the decoders; tests
# check every encoding against rclpy's deserialisation.


class _Writer:
    """Sequential writes of a little-endian classic CDR payload."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = bytearray(CDR_LE + b"\x00\x00")

    def align(self, size: int) -> None:
        self.data += bytes(-(len(self.data) - 4) % size)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.data += _UINT32.pack(value)

    def stamp(self, time_ns: int) -> None:
        self.align(4)
        self.data += _INT32_PAIR.pack(time_ns // 1_000_000_000, time_ns % 1_000_000_000)

    def string(self, text: str) -> None:
        encoded = text.encode("utf-8")
        self.uint32(len(encoded) + 1)
        self.data += encoded + b"\x00"

    def header(self, time_ns: int, frame_id: str) -> None:
        self.stamp(time_ns)
        self.string(frame_id)

    def strings(self, texts: Sequence[str]) -> None:
        self.uint32(len(texts))
        for text in texts:
            self.string(text)

    def doubles(self, values: Sequence[float]) -> None:
        self.align(8)
        self.data += struct.pack(f"<{len(values)}d", *values)

    def double_sequence(self, values: Sequence[float]) -> None:
        self.uint32(len(values))
        if len(values):
            self.doubles(values)


def encode_joint_state(time_ns: int, names: Sequence[str], position: Sequence[float] | None, velocity: Sequence[float] | None) -> bytes:
    """sensor_msgs/JointState (empty frame id, no effort), as :func:`messages.joint_state` builds it."""
    writer = _Writer()
    writer.header(time_ns, "")
    writer.strings(names)
    writer.double_sequence(() if position is None else [float(v) for v in position])
    writer.double_sequence(() if velocity is None else [float(v) for v in velocity])
    writer.double_sequence(())
    return bytes(writer.data)


def encode_joint_trajectory(time_ns: int, frame_id: str, names: Sequence[str], offsets_ns: Sequence[int], configurations: Sequence[Sequence[float]]) -> bytes:
    """trajectory_msgs/JointTrajectory: one point per configuration, positions and time_from_start only."""
    writer = _Writer()
    writer.header(time_ns, frame_id)
    writer.strings(names)
    writer.uint32(len(configurations))
    for offset_ns, configuration in zip(offsets_ns, configurations, strict=True):
        writer.double_sequence([float(v) for v in configuration])
        for _ in range(3):  # velocities, accelerations, effort
            writer.double_sequence(())
        writer.stamp(int(offset_ns))
    return bytes(writer.data)


def encode_path(time_ns: int, frame_id: str, poses: Sequence[tuple[int, Sequence[float]]]) -> bytes:
    """nav_msgs/Path of (stamp ns, (x, y, z, qx, qy, qz, qw)) poses, every pose in ``frame_id``."""
    writer = _Writer()
    writer.header(time_ns, frame_id)
    writer.uint32(len(poses))
    for stamp_ns, pose in poses:
        writer.header(int(stamp_ns), frame_id)
        writer.doubles([float(v) for v in pose])
    return bytes(writer.data)


def trimmed_marker_array(data: bytes) -> bytes:
    """A serialized MarkerArray without what follows its last field.

    rclpy's ``serialize_message`` can return a buffer longer than the message, its tail
    uninitialised memory (12 bytes of it after a JointTrajectory, measured): a message kept and
    re-published as bytes must not carry that.
    """
    reader = _Reader(data)
    for _ in range(reader.uint32()):
        _decode_marker(reader)
    return bytes(data[:4 + reader.offset])


def marker_offsets(data: bytes) -> list[tuple[int, int]]:
    """Byte offsets in a serialized MarkerArray of every marker's header stamp and pose position."""
    reader = _Reader(data)
    offsets = []
    for _ in range(reader.uint32()):
        reader.align(4)
        stamp = 4 + reader.offset
        reader.stamp()
        reader.string()  # frame_id
        reader.string()  # ns
        reader.skip(12, 4)  # id, type, action
        reader.align(8)
        offsets.append((stamp, 4 + reader.offset))
        reader.offset = stamp - 4
        _decode_marker(reader)
    return offsets


def patch_markers(data: bytes, offsets: Sequence[tuple[int, int]], time_ns: int, positions: Sequence[Sequence[float]] | None = None) -> bytes:
    """``data`` with every marker's stamp set to ``time_ns`` (and position i to ``positions[i]``)."""
    copy = bytearray(data)
    for index, (stamp, pose) in enumerate(offsets):
        _INT32_PAIR.pack_into(copy, stamp, time_ns // 1_000_000_000, time_ns % 1_000_000_000)
        if positions is not None:
            _THREE_DOUBLES.pack_into(copy, pose, *(float(v) for v in positions[index]))
    return bytes(copy)


def encode_clock(time_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    writer = _Writer()
    writer.stamp(time_ns)
    return bytes(writer.data)


def encode_vector(label: str, values: Sequence[float]) -> bytes:
    """std_msgs/Float64MultiArray of one dimension ``label`` (size = stride = len(values), offset 0)."""
    writer = _Writer()
    writer.uint32(1)  # layout.dim: one MultiArrayDimension
    writer.string(label)
    writer.uint32(len(values))
    writer.uint32(len(values))
    writer.uint32(0)  # layout.data_offset
    writer.double_sequence([float(v) for v in values])
    return bytes(writer.data)


class RepeatedMarkerArrays:
    """Recognises a serialized MarkerArray equal to the last one kept, but for its stamps.

    The camera re-sends the same encoded obstacles under each new stamp (messages.RestampedMarkers),
    so a receiver can reuse what it derived from the last array (validation, primitives) instead of
    decoding again: an array is the same when copying its first stamp into the kept bytes, at
    every marker's stamp offset, gives exactly its bytes.
    """

    def __init__(self) -> None:
        self._data: bytes | None = None
        self._offsets: list[tuple[int, int]] = []
        self._result: Any = None

    def recall(self, data: bytes) -> tuple[int, Any] | None:
        """(stamp ns, the kept result) if ``data`` is the kept array under another stamp, else None."""
        if self._data is None or len(data) != len(self._data):
            return None
        sec, nanosec = _INT32_PAIR.unpack_from(data, self._offsets[0][0])
        stamp_ns = sec * 1_000_000_000 + nanosec
        if patch_markers(self._data, self._offsets, stamp_ns) != data:
            return None
        return stamp_ns, self._result

    def keep(self, data: bytes, result: Any) -> None:
        """Keep ``data`` (a little-endian CDR MarkerArray with at least one marker) and its result."""
        try:
            offsets = marker_offsets(data)
        except (ValueError, struct.error, UnicodeDecodeError, IndexError):
            offsets = []
        if offsets:
            self._data, self._offsets, self._result = bytes(data), offsets, result
        else:
            self._data = None
