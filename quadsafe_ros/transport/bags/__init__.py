"""rosbag2 bags (MCAP storage, metadata version 9) written and read with ``rosbags``.

What a real Jazzy ``ros2 bag record -s mcap`` produces is our reference
(``tests/data/ros2_golden/bag_real_jazzy``): a directory with one ``.mcap`` file
and a ``metadata.yaml`` whose topics carry the publishers' offered QoS profiles and
the RIHS01 ``type_description_hash``, ``ros_distro: jazzy``. ``rosbags.rosbag2.Writer``
writes almost exactly that; ``writer.py`` adds what it leaves out:

- ``ros_distro`` is ours to choose (``jazzy``) instead of ``rosbags``, in
  ``metadata.yaml`` and in the copy rosbag2 keeps inside the MCAP file, and both
  list their keys in rosbag2's order;
- each MCAP channel carries ``topic_type_hash`` next to ``offered_qos_profiles``,
  and each message the sender's time as ``publish_time`` (the receive time is the
  ``log_time``), as rosbag2's MCAP plugin writes them;
- periodic flushing: rosbags keeps messages in a 1 MiB in-memory chunk, which at
  500 Hz of PoseStamped is ~20 s of data. :meth:`BagWriter.flush` closes the
  chunk and hands it to the OS every ``flush_interval`` seconds, so a process that
  dies mid-record loses at most that fraction of a second, and
  :func:`reindex` turns what it left behind into a complete bag again (the
  analogue of ``ros2 bag reindex``).

The map: every public name, by module (importing this package imports ``rosbags``, not
``cyclonedds``; all re-exported here except the recorder's).

qos.py, QoS in bag form:
    INFINITE                         rmw's infinite duration as rosbag2 writes it
    make_qos                         a profile as ``offered_qos_profiles`` stores it
    qos_summary                      one line per profile
    offered_qos_yaml                 profiles exactly as metadata.yaml (v9) has them
writer.py:
    BagWriter                        a bag being written: topics, CDR messages, flushing
    ROS_DISTRO, BAG_VERSION          'jazzy', metadata version 9
reader.py:
    BagMessage                       topic, type, receive time, CDR bytes, decoded message
    read_bag                         a bag's messages in timestamp order
info.py:
    TopicInfo, BagInfo               metadata.yaml parsed
    bag_info                         parse a bag's metadata.yaml
    format_bag_info                  the ``ros2 bag info`` report
    McapContent, mcap_content        what the MCAP files hold (summary or scan)
    bag_disagreements                where metadata.yaml and the MCAP files disagree
reindex.py:
    reindex                          complete a bag whose writer was killed
recorder.py (talks DDS, imports ``cyclonedds``: import it from its module):
    BagRecorder                      ``quadsafe bag record``
    RecordStats                      what a recording counted
    offered_qos_from_dds             a discovered writer's QoS in bag form
    dds_to_ros_topic, dds_to_ros_type  DDS names -> ROS names
"""

from quadsafe_ros.transport.bags.info import (
    BagInfo,
    McapContent,
    TopicInfo,
    bag_disagreements,
    bag_info,
    format_bag_info,
    mcap_content,
)
from quadsafe_ros.transport.bags.qos import INFINITE, make_qos, offered_qos_yaml, qos_summary
from quadsafe_ros.transport.bags.reader import BagMessage, read_bag
from quadsafe_ros.transport.bags.reindex import reindex
from quadsafe_ros.transport.bags.writer import BAG_VERSION, ROS_DISTRO, BagWriter

__all__ = [
    "BAG_VERSION",
    "INFINITE",
    "ROS_DISTRO",
    "BagInfo",
    "BagMessage",
    "BagWriter",
    "McapContent",
    "TopicInfo",
    "bag_disagreements",
    "bag_info",
    "format_bag_info",
    "make_qos",
    "mcap_content",
    "offered_qos_yaml",
    "qos_summary",
    "read_bag",
    "reindex",
]
