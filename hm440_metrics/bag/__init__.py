"""rosbag2-compatible MCAP bags, written without rosbag2 (and without an rclpy Context).

A bag is a folder ``DIR`` holding ``DIR_0.mcap`` and ``metadata.yaml``, laid out
as ``ros2 bag record -s mcap`` on Jazzy lays it out, so that ``ros2 bag
info/play``, Foxglove and PlotJuggler open it:

* MCAP profile ``ros2``; one schema per message type, named ``pkg/msg/Type``,
  encoding ``ros2msg``, holding the type's full definition the way
  rosbag2_storage_mcap writes it: the type's own ``.msg`` text, then for every
  nested type (depth first, dependencies of a type in sorted order, each type
  once) ``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n"`` and that type's text;
* one channel per topic, message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (a YAML string) and ``topic_type_hash``;
* messages are CDR bytes (``rclpy.serialization.serialize_message``) with
  log_time = publish_time = the time the caller passes (int nanoseconds:
  simulated time here);
* an MCAP metadata record ``rosbag2`` with key ``serialized_metadata`` (the
  bag metadata as YAML), which rosbag2 reads to learn the metadata version
  (written at open so a crashed file has one, and again at close);
* ``metadata.yaml``: ``rosbag2_bagfile_information`` version 9.

Crash safety: messages are collected in chunks (``chunk_size`` bytes,
uncompressed by default like rosbag2); each finished chunk is written and
flushed to the OS at once, and ``metadata.yaml`` is rewritten then with the
counts of everything on disk. A recorder killed before ``close()`` loses only
the chunk in progress; :func:`scan_bag` reads what a truncated file holds and
:func:`recover_bag` writes a complete bag from it.

This package imports neither ROS nor rclpy: it writes CDR bytes; a writer given
``serialize`` (rclpy.serialization.serialize_message, by the ROS layer) also takes
message objects. Modules: format (names, schemas, QoS, metadata.yaml), writer,
reader, recovery (a killed recorder's bag).
"""
from __future__ import annotations

from .format import (DEFAULT_CHUNK_SIZE, DEFAULT_QOS_YAML, METADATA_FILE, PARAMS_FILE_KEY, PARAMS_OVERRIDES_KEY,
                     PLATFORM_KEY, SENT_KEY, TIME_BASE_KEY, BagError, bag_file_name, msg_dependencies, normalize_type_name, qos_profile_yaml, read_metadata,
                     schema_text, type_hash, type_name_of)
from .reader import BagMessage, read_bag
from .recovery import ScanResult, recover_bag, scan_bag
from .writer import BagWriter

__all__ = [
    "BagError", "BagWriter", "BagMessage", "ScanResult", "DEFAULT_QOS_YAML", "DEFAULT_CHUNK_SIZE",
    "qos_profile_yaml", "schema_text", "type_hash", "normalize_type_name", "type_name_of",
    "read_bag", "read_metadata", "scan_bag", "recover_bag", "bag_file_name", "PARAMS_FILE_KEY",
    "PARAMS_OVERRIDES_KEY", "PLATFORM_KEY", "METADATA_FILE", "msg_dependencies", "SENT_KEY", "TIME_BASE_KEY",
]
