"""A bag opened (a rosbag2 directory, or one .db3 / .mcap file) and its messages
deserialized, with the pure-Python ``rosbags``."""

from __future__ import annotations

import contextlib
import functools
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from calibrate.exceptions import BagReadError

try:  # the sqlite3 storage of rosbags; its errors can surface while reading messages
    import apsw

    _STORAGE_ERRORS: tuple[type[BaseException], ...] = (ReaderError, OSError, apsw.Error)
except ImportError:  # pragma: no cover
    _STORAGE_ERRORS = (ReaderError, OSError)


@functools.cache
def _typestore() -> Any:
    # sensor_msgs Image/CameraInfo/JointState/Imu are unchanged from Foxy to Jazzy.
    return get_typestore(Stores.ROS2_HUMBLE)


@contextlib.contextmanager
def open_bag(path: Path) -> Iterator[Reader]:
    """The bag at ``path``, open for reading (closed on leaving)."""
    if not path.exists():
        raise BagReadError(
            f"{path}: no such bag (a rosbag2 directory with metadata.yaml, or a .db3 / .mcap file)"
        )
    try:
        reader = Reader(path)
        reader.open()
    except _STORAGE_ERRORS as error:
        raise BagReadError(f"{path}: cannot open the bag: {error}") from None
    try:
        yield reader
    finally:
        reader.close()


def topic_types(reader: Reader) -> dict[str, str | None]:
    """Topic -> its message type (None: several types) of every topic in the bag."""
    return {name: info.msgtype for name, info in reader.topics.items()}


def read_messages(reader: Reader, topics: Sequence[str], source: str) -> Iterator[tuple[str, Any]]:
    """(topic, deserialized message) of ``topics`` in bag order."""
    connections = [c for c in reader.connections if c.topic in topics]
    store = _typestore()
    counts: Counter[str] = Counter()
    iterator = reader.messages(connections=connections)
    while True:
        try:
            connection, _, raw = next(iterator)
        except StopIteration:
            return
        except _STORAGE_ERRORS as error:
            raise BagReadError(f"{source}: cannot read the messages: {error}") from None
        topic = connection.topic
        try:
            message = store.deserialize_cdr(raw, connection.msgtype)
        except SerdeError as error:
            raise BagReadError(
                f"{source}: {topic} message {counts[topic]}: cannot decode the "
                f"{connection.msgtype}: {error}"
            ) from None
        counts[topic] += 1
        yield topic, message
