"""MCAP bags in the layout rosbag2 (Jazzy) writes, readable by ``ros2 bag``, Foxglove and rosbags.

* :class:`~avoidman_ros.bag.writer.BagWriter` writes serialized CDR messages (from rclpy
  ``raw=True`` subscriptions or ``rclpy.serialization.serialize_message``) into a chunked,
  compressed MCAP file with profile ``ros2``, ``ros2msg`` schemas, ``offered_qos_profiles`` /
  ``topic_type_hash`` channel metadata and the ``rosbag2`` metadata record.
* :class:`~avoidman_ros.bag.reader.BagReader` reads such files back, decodes messages with rclpy
  (or with mcap_ros2 on a machine without rclpy), and reads truncated files up to the damage.
* :mod:`~avoidman_ros.bag.schemas` builds the ``ros2msg`` schema text from the installed
  ``.msg`` files, exactly as rosbag2 does.

The error classes live here so writer and reader share them without importing each other.
"""


class BagError(Exception):
    """A bag cannot be written or read; the message is one line naming the file and the problem."""


class BagDamagedWarning(UserWarning):
    """A bag is truncated or corrupt; messages are read up to the damage."""


from avoidman_ros.bag.reader import BagMessage, BagReader, RawBagMessage, TopicInfo  # noqa: E402
from avoidman_ros.bag.writer import BagWriter  # noqa: E402

__all__ = [
    "BagDamagedWarning",
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "RawBagMessage",
    "TopicInfo",
]
