"""The images of a bag written: each image paired with the samples around it as it is
read (fail early), the paired ones written as files of the dataset."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader

from calibrate.exceptions import BagMessageError, BagPairingError
from calibrate.session.dataset import CAMERA_IMAGE_PATTERN, IMAGE_PATTERN
from calibrate.session.rosbag.bag_file import read_messages
from calibrate.session.rosbag.messages import image_file
from calibrate.session.rosbag.pairing import pair_stamps
from calibrate.session.rosbag.samples import BagSamples
from calibrate.session.rosbag.series import SampleStream
from calibrate.session.rosbag.stamps import NS, format_stamp, stamp_ns
from ipm.camera import CameraModel
from robot_description.plumbing.files import atomic_write_bytes
from robot_description.plumbing.progress import Progress


@dataclass
class KeptImages:
    """Images written (frame id = message index, stamp [ns], path), and those left out."""

    kept: list[tuple[int, int, str]] = field(default_factory=list)
    count: int = 0
    left_out: Counter[str] = field(default_factory=Counter)

    def add(self, other: KeptImages) -> None:
        """Those of another image topic added."""
        self.kept += other.kept
        self.count += other.count
        self.left_out.update(other.left_out)


@dataclass(frozen=True)
class ImageWriteSettings:
    """One image topic to write, and how.

    Attributes:
        topic: the image topic.
        compressed: its messages are ``sensor_msgs/CompressedImage`` (else ``Image``).
        camera: the intrinsics its images must match in size.
        camera_name: several cameras: this topic's camera, its images under
            ``images/<camera_name>/``; None: the one camera, under ``images/``.
        slot: (k, n): image i of camera k of n is frame ``i * n + k``.
        max_gap: [s] largest distance from an image to the samples on both sides.
        skip_unpaired: leave unpaired images out (counted) instead of raising.
        source: the bag, as messages name it.
    """

    topic: str
    compressed: bool
    camera: CameraModel
    max_gap: float
    skip_unpaired: bool
    source: str
    camera_name: str | None = None
    slot: tuple[int, int] = (0, 1)


def write_images(
    reader: Reader,
    samples: BagSamples,
    settings: ImageWriteSettings,
    out: Path,
    written: list[Path],
    bar: Progress,
) -> KeptImages:
    """Pair each image of ``settings.topic`` as it is read, write the paired ones into
    ``out`` (each path appended to ``written``)."""
    images = KeptImages()
    seen: dict[int, int] = {}
    topic, source = settings.topic, settings.source
    for index, (_, message) in enumerate(read_messages(reader, [topic], source)):
        images.count = index + 1
        where = f"{source}: {topic} message {index}"
        stamp = stamp_ns(message.header)
        _check_stamp(stamp, index, seen, where)
        failure = _unpaired(samples, samples.seconds(np.array([stamp])), settings.max_gap)
        if failure is not None:
            stream, reason = failure
            if not settings.skip_unpaired:
                raise BagPairingError(
                    f"{where} at stamp {format_stamp(stamp)}: {reason} (header stamps: are "
                    f"they from another clock?); raise --max-pairing-gap or leave such images "
                    f"out with --skip-unpaired"
                )
            images.left_out["without " + stream.label.split(" on ")[0]] += 1
            bar.update(index + 1)
            continue
        data, suffix = _checked_image(message, settings, where)
        frame_id = index * settings.slot[1] + settings.slot[0]
        relative = _image_path(frame_id, settings.camera_name, suffix)
        atomic_write_bytes(out / relative, data)
        written.append(out / relative)
        images.kept.append((frame_id, stamp, relative))
        bar.update(index + 1)
    _check_some_kept(images, settings)
    return images


def _check_stamp(stamp: int, index: int, seen: dict[int, int], where: str) -> None:
    """A non-zero stamp of its own (``seen``: stamp -> message index, updated)."""
    if stamp == 0:
        raise BagMessageError(
            f"{where}: header stamp is zero; the camera driver must stamp its images"
        )
    if stamp in seen:
        raise BagMessageError(
            f"{where}: same header stamp {format_stamp(stamp)} as message {seen[stamp]}; "
            f"each image needs its own capture stamp"
        )
    seen[stamp] = index


def _unpaired(
    samples: BagSamples, when: np.ndarray, max_gap: float
) -> tuple[SampleStream, str] | None:
    """The first stream without samples around ``when`` (1,) [s], with the reason."""
    for stream in samples.streams:
        pairing = pair_stamps(stream.stamps, when, max_gap)
        if pairing.paired[0]:
            continue

        def side(gap: float, word: str) -> str:
            if not math.isfinite(gap):
                return f"{word} none"
            return f"{word} {1e3 * gap:.1f} ms" if gap < 1.0 else f"{word} {gap:.3f} s"

        first = samples.origin + int(round(stream.stamps[0] * NS))
        last = samples.origin + int(round(stream.stamps[-1] * NS))
        return stream, (
            f"no {stream.label} within {max_gap:g} s on both sides "
            f"({side(float(pairing.before[0]), 'previous')}, "
            f"{side(float(pairing.after[0]), 'next')}); those samples cover "
            f"{format_stamp(first)} .. {format_stamp(last)}"
        )
    return None


def _checked_image(message: Any, settings: ImageWriteSettings, where: str) -> tuple[bytes, str]:
    """The file bytes and suffix of an image of the camera model's size."""
    camera = settings.camera
    grey, data, suffix = image_file(message, settings.compressed, where)
    if grey.shape != (camera.height, camera.width):
        raise BagMessageError(
            f"{where}: image is {grey.shape[1]} x {grey.shape[0]} px but the camera model "
            f"is {camera.width} x {camera.height} px"
        )
    return data, suffix


def _image_path(frame_id: int, camera_name: str | None, suffix: str) -> str:
    """The image's path in the dataset (the dataset's default name, with the file's suffix)."""
    pattern = (
        IMAGE_PATTERN.format(frame_id)
        if camera_name is None
        else CAMERA_IMAGE_PATTERN.format(camera=camera_name, frame=frame_id)
    )
    return pattern.removesuffix(".png") + suffix


def _check_some_kept(images: KeptImages, settings: ImageWriteSettings) -> None:
    if images.count == 0:
        raise BagMessageError(f"{settings.source}: {settings.topic} has no image message")
    if not images.kept:
        raise BagPairingError(
            f"{settings.source}: none of the {images.count} images on {settings.topic} is "
            "paired: " + ", ".join(f"{n} {reason}" for reason, n in images.left_out.items())
        )
