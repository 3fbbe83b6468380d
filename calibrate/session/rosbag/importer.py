"""``import_bag``: one recording of the robot on the carpet (a ROS 2 bag) -> a dataset
with its images, of the target's point layout the caller gives (no detections yet:
the caller's target detects them in the written dataset).

The steps: the settings checked; the bag opened and a topic chosen for each
role; the small topics read (joints, IMU, CameraInfo, URDF) and checked
against the robot; every image paired and written; frames.csv, imu.csv and
joints.csv made from the samples; the dataset written.
A failed import into a new or empty directory removes what it wrote.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rosbags.rosbag2 import Reader

from calibrate.exceptions import BagError, BagTopicError, DatasetError
from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement, PointLayout
from calibrate.session.rosbag.bag_file import open_bag, topic_types
from calibrate.session.rosbag.frames import frame_table, joint_stream_of
from calibrate.session.rosbag.images import ImageWriteSettings, KeptImages, write_images
from calibrate.session.rosbag.messages import camera_model_of
from calibrate.session.rosbag.recording import Recording, read_recording
from calibrate.session.rosbag.report import BagImport
from calibrate.session.rosbag.samples import BagSamples, checked_samples
from calibrate.session.rosbag.series import ORIENTATION_MODES
from calibrate.session.rosbag.stamps import NS
from calibrate.session.rosbag.topics import (
    COMPRESSED_IMAGE_TYPE,
    ROBOT_DESCRIPTION_TOPIC,
    ROLES,
    STRING_TYPE,
    BagCamera,
    BagTopics,
    select_topic,
    topic_list,
)
from calibrate.session.writer import write_dataset
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.progress import Progress
from robot_description.urdf import BUNDLED_ROBOTS

#: Default largest distance [s] from an image to the samples around it.
DEFAULT_MAX_PAIRING_GAP = 0.05
#: Metadata key in dataset.yaml with the bag, topics and stamp origin.
METADATA_KEY = "ros2_bag"
#: The URDF of /robot_description, kept in the dataset when no robot is given.
_BAG_URDF = "robot.urdf"


@dataclass(frozen=True)
class BagImportSettings:
    """What :func:`import_bag` reads from a bag, and how it writes the dataset.

    Attributes:
        topics: topic of each role (default: the one topic of each message type).
        robot: URDF path or bundled name; None: the bag's /robot_description
            (std_msgs/String), written as robot.urdf.
        config: robot config file (robot-config v1).
        camera: intrinsics (camera_info YAML / OpenCV file, or CameraModel)
            instead of a CameraInfo topic.
        cameras: several cameras (a dataset v2 with ``cameras:`` and a ``camera``
            column): each camera's name (the robot config's), image topic and
            CameraInfo topic or intrinsics; replaces ``topics.image``,
            ``topics.camera_info`` and ``camera``. Image i of camera k (of n) is
            frame ``i * n + k``, in ``images/<camera>/``.
        orientation: 'field' (the Imu orientation), 'ekf' (raw gyro / accel,
            filtered at calibration), or 'auto' (field when every Imu message has
            one: orientation_covariance[0] != -1 and a non-zero quaternion).
        max_pairing_gap: [s] largest distance from an image to the samples on both sides.
        placement: feet centre on the carpet [m, m, rad] (default 0, 0, 0).
        skip_unpaired: leave unpaired images out (counted) instead of raising.
        ignore_unknown_joints: leave JointState names the URDF lacks out (reported).
        joint_stream: also write the JointState samples as joints.csv (a dataset
            v2: calibration then estimates the camera's time offset); frames.csv
            keeps the joints paired at each image's stamp either way.
        overwrite: write into a non-empty output directory.
        progress: progress lines on ``stream`` (default stderr).
        stream: where the progress lines go.
    """

    topics: BagTopics = field(default_factory=BagTopics)
    robot: str | os.PathLike[str] | None = None
    config: str | os.PathLike[str] | None = None
    camera: str | os.PathLike[str] | CameraModel | None = None
    cameras: tuple[BagCamera, ...] = ()
    orientation: str = "auto"
    max_pairing_gap: float = DEFAULT_MAX_PAIRING_GAP
    placement: Placement | None = None
    skip_unpaired: bool = False
    ignore_unknown_joints: bool = False
    joint_stream: bool = True
    overwrite: bool = False
    progress: bool = False
    stream: TextIO | None = None


def import_bag(
    bag: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    layout: PointLayout,
    settings: BagImportSettings | None = None,
) -> BagImport:
    """Write the dataset of a ROS 2 bag into ``out_dir``, with an empty detections.csv.

    Args:
        bag: rosbag2 directory (metadata.yaml + .db3 or .mcap), or one .db3 / .mcap file.
        out_dir: dataset directory to write (new or empty, unless ``settings.overwrite``).
        layout: the points the robot looked at (the carpet's markers, e.g. the
            paper's carpet ``default_carpet()``), written as the dataset's layout.
        settings: what to read and how (default :class:`BagImportSettings`).

    Raises:
        BagReadError, BagTopicError, BagMessageTypeError, BagMessageError,
        BagJointError, BagPairingError: what is wrong in the bag, named.
        BagError: settings that contradict each other (:func:`check_settings`).
        DatasetError: a non-empty ``out_dir``.
    """
    settings = settings or BagImportSettings()
    bag, out = Path(bag), Path(out_dir)
    check_settings(settings)
    created = not out.exists()
    fresh = check_out_dir(out, settings.overwrite)
    camera = _camera_file(settings.camera)
    model = RobotModel.load(settings.robot, settings.config) if settings.robot is not None else None
    written: list[Path] = []
    try:
        with open_bag(bag) as reader:
            contents = _read_bag(reader, str(bag), out, settings, model, camera, written)
        frames, imu_samples, report = frame_table(
            contents.samples,
            contents.images,
            float(settings.max_pairing_gap),
            contents.cameras_of if settings.cameras else None,
        )
        dataset = _dataset(bag, out, settings, layout, contents, frames, imu_samples)
        write_dataset(dataset, out)
    except BaseException:
        if fresh:  # no half dataset; an overwritten one keeps what it had
            _remove_written(out, written, created)
        raise
    return BagImport(
        dataset_dir=out,
        bag=bag,
        topics=contents.topics,
        image_type=contents.image_type,
        orientation=contents.samples.mode,
        images=contents.images.count,
        frames=len(frames),
        pairing=report,
        dropped_samples=contents.samples.dropped,
        ignored_joints=contents.samples.ignored,
        joint_samples=0 if dataset.joint_stream is None else len(dataset.joint_stream),
    )


def check_out_dir(out: Path, overwrite: bool) -> bool:
    """True when ``out`` is new or empty (then a failed import may clean up after itself)."""
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out}: exists and is not a directory")
    fresh = not out.is_dir() or not any(out.iterdir())
    if not fresh and not overwrite:
        raise DatasetError(
            f"{out}: directory exists and is not empty; choose a new dataset directory or "
            f"overwrite (--force)"
        )
    return fresh


# ---------------------------------------------------------------------------- settings


def check_settings(settings: BagImportSettings) -> None:
    """The options that contradict each other or are out of range, refused (BagError)."""
    topics = settings.topics
    if settings.orientation not in ORIENTATION_MODES:
        raise BagError(
            f"orientation: expected one of {', '.join(ORIENTATION_MODES)}, "
            f"got {settings.orientation!r}"
        )
    gap = settings.max_pairing_gap
    if not (isinstance(gap, int | float) and 0 < gap < math.inf):
        raise BagError(f"--max-pairing-gap: expected a positive number [s], got {gap!r}")
    if settings.camera is not None and topics.camera_info is not None:
        raise BagError("give either a camera file or a CameraInfo topic, not both")
    if settings.cameras:
        if (
            topics.image is not None
            or topics.camera_info is not None
            or settings.camera is not None
        ):
            raise BagError(
                "--camera NAME:IMAGE_TOPIC:INFO_TOPIC (several cameras) replaces --image-topic, "
                "--camera-info-topic and a camera file: give one or the other"
            )
        names = [c.name for c in settings.cameras]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise BagError(f"--camera: camera(s) {twice} given more than once")


def _camera_file(camera: str | os.PathLike[str] | CameraModel | None) -> CameraModel | None:
    if camera is None or isinstance(camera, CameraModel):
        return camera
    return CameraModel.from_file(camera)


# ------------------------------------------------------------------------ the bag read


@dataclass(frozen=True, eq=False)
class _BagContents:
    """What was read from the bag, and the files written of it so far.

    Attributes:
        selected: role -> topic (None: not read from the bag).
        camera_topics: several cameras: name -> (image topic, CameraInfo topic or None).
        recording: everything but the images.
        robot_reference: the robot of dataset.yaml.
        samples: the checked non-image data.
        models: several cameras: name -> intrinsics.
        images: the images written and left out.
        cameras_of: frame id -> its camera's name (None: the one camera).
        image_type: the message type(s) of the images.
    """

    selected: dict[str, str | None]
    camera_topics: dict[str, tuple[str, str | None]]
    recording: Recording
    robot_reference: str
    samples: BagSamples
    models: dict[str, CameraModel]
    images: KeptImages
    cameras_of: dict[int, str | None]
    image_type: str

    @property
    def topics(self) -> dict[str, str]:
        """Role -> topic read (``image:<camera>``, ``camera_info:<camera>`` for several)."""
        topics = {role: t for role, t in self.selected.items() if t is not None}
        for name, (image_topic, info_topic) in self.camera_topics.items():
            topics[f"image:{name}"] = image_topic
            if info_topic is not None:
                topics[f"camera_info:{name}"] = info_topic
        return topics


def _read_bag(
    reader: Reader,
    source: str,
    out: Path,
    settings: BagImportSettings,
    model: RobotModel | None,
    camera: CameraModel | None,
    written: list[Path],
) -> _BagContents:
    """Topics chosen, the small topics read and checked, every image paired and written
    into ``out`` (each file appended to ``written``); ``source``: the bag as messages
    name it."""
    present = topic_types(reader)
    selected = _selected_topics(present, settings, camera, source)
    camera_topics = _camera_topics(present, settings.cameras, source)
    if model is None and present.get(ROBOT_DESCRIPTION_TOPIC) != STRING_TYPE:
        raise BagTopicError(
            f"{source}: no robot given and no {ROBOT_DESCRIPTION_TOPIC} ({STRING_TYPE}) "
            f"topic to read the URDF from; pass --robot URDF|NAME; {topic_list(present)}"
        )
    recording = read_recording(
        reader, selected, model is None, source,
        [t for _, t in camera_topics.values() if t is not None],
    )  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    robot_reference = _robot_reference(out, settings.robot, recording, written)
    if model is None:
        model = RobotModel.load(out / robot_reference, settings.config)
    models = _camera_models(settings.cameras, camera_topics, model, recording, source)
    samples = checked_samples(
        recording, selected, model, next(iter(models.values())) if models else camera,
        settings.orientation, settings.ignore_unknown_joints, source,
    )  # fmt: skip
    jobs = _image_jobs(selected, camera_topics, present, models, samples, settings, source)
    images, cameras_of = _write_all_images(reader, samples, jobs, out, written, settings)
    image_type = ", ".join(sorted({str(present[job.topic]) for job in jobs}))
    return _BagContents(
        selected, camera_topics, recording, robot_reference, samples, models, images,
        cameras_of, image_type,
    )  # fmt: skip


def _selected_topics(
    present: dict[str, str | None],
    settings: BagImportSettings,
    camera: CameraModel | None,
    source: str,
) -> dict[str, str | None]:
    """Role -> topic: the one given or the bag's one of its type; None where a camera
    file or the several cameras' topics take the role's place."""
    return {
        role: None
        if (role == "camera_info" and camera is not None)
        or (settings.cameras and role in ("image", "camera_info"))
        else select_topic(present, getattr(settings.topics, role), role, source)
        for role in ROLES
    }


def _camera_topics(
    present: dict[str, str | None], cameras: Sequence[BagCamera], source: str
) -> dict[str, tuple[str, str | None]]:
    """Several cameras: name -> (image topic, CameraInfo topic or None with a file)."""
    return {
        c.name: (
            select_topic(present, c.image, "image", source),
            None
            if c.file is not None
            else select_topic(present, c.camera_info, "camera_info", source),
        )
        for c in cameras
    }


def _robot_reference(
    out: Path, robot: str | os.PathLike[str] | None, recording: Recording, written: list[Path]
) -> str:
    """The robot of dataset.yaml: ``robot``, or the URDF of /robot_description kept in
    the dataset."""
    if robot is not None:
        return _dataset_reference(robot, out)
    atomic_write_text(out / _BAG_URDF, recording.urdf_text or "")
    written.append(out / _BAG_URDF)
    return _BAG_URDF


def _dataset_reference(path: str | os.PathLike[str], out: Path) -> str:
    """dataset.yaml reference: a bundled name, or the path relative to the dataset."""
    if isinstance(path, str) and path in BUNDLED_ROBOTS:
        return path
    return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()


def _camera_models(
    cameras: Sequence[BagCamera],
    camera_topics: dict[str, tuple[str, str | None]],
    model: RobotModel,
    recording: Recording,
    source: str,
) -> dict[str, CameraModel]:
    """Several cameras: name -> intrinsics (its file, or its CameraInfo messages); every
    name one of the robot config's cameras."""
    models: dict[str, CameraModel] = {}
    for c in cameras:
        if c.name not in model.camera_names:
            raise BagError(
                f"--camera {c.name}: not a camera of the robot config "
                f"{model.config.source} ({', '.join(model.camera_names)})"
            )
        info = camera_topics[c.name][1]
        models[c.name] = c.file or camera_model_of(
            recording.camera_infos_by_topic[str(info)], f"{source}: {info}"
        )
    return models


def _image_jobs(
    selected: dict[str, str | None],
    camera_topics: dict[str, tuple[str, str | None]],
    present: dict[str, str | None],
    models: dict[str, CameraModel],
    samples: BagSamples,
    settings: BagImportSettings,
    source: str,
) -> list[ImageWriteSettings]:
    """How to write each image topic: the one camera's, or each of several cameras'."""
    topics = (
        [(str(selected["image"]), None)]
        if not settings.cameras
        else [(camera_topics[c.name][0], c.name) for c in settings.cameras]
    )
    return [
        ImageWriteSettings(
            topic=image_topic,
            compressed=str(present[image_topic]) == COMPRESSED_IMAGE_TYPE,
            camera=models[name] if name else samples.camera,
            max_gap=float(settings.max_pairing_gap),
            skip_unpaired=settings.skip_unpaired,
            source=source,
            camera_name=name,
            slot=(k, len(topics)),
        )
        for k, (image_topic, name) in enumerate(topics)
    ]


def _write_all_images(
    reader: Reader,
    samples: BagSamples,
    jobs: list[ImageWriteSettings],
    out: Path,
    written: list[Path],
    settings: BagImportSettings,
) -> tuple[KeptImages, dict[int, str | None]]:
    """The images of every job written, each topic with its progress line; frame id ->
    camera name."""
    images, cameras_of = KeptImages(), {}
    for job in jobs:
        name = job.camera_name
        total = sum(c.msgcount for c in reader.connections if c.topic == job.topic)
        bar = Progress(
            total, f"images {name}" if name else "images", settings.stream, settings.progress
        )
        these = write_images(reader, samples, job, out, written, bar)
        images.add(these)
        cameras_of.update({kept[0]: name for kept in these.kept})
    return images, cameras_of


# ----------------------------------------------------------------------- the dataset


def _dataset(
    bag: Path,
    out: Path,
    settings: BagImportSettings,
    layout: PointLayout,
    contents: _BagContents,
    frames: FrameTable,
    imu_samples: ImuSamples | None,
) -> Dataset:
    """The dataset of the import (no detections yet), rooted at ``out``."""
    samples = contents.samples
    return Dataset(
        root=out,
        robot_urdf=contents.robot_reference,
        robot_config=(
            None if settings.config is None else _dataset_reference(Path(settings.config), out)
        ),
        camera=samples.camera,
        carpet=layout,
        placement=settings.placement or Placement(),
        orientation="frames" if samples.mode == "field" else "imu",
        frames=frames,
        detections=Detections.empty(with_corners=True),
        imu=imu_samples,
        images={k[0]: k[2] for k in contents.images.kept},
        metadata=_metadata(bag, settings, contents),
        joint_stream=joint_stream_of(samples) if settings.joint_stream else None,
        cameras=contents.models or None,
    )


def _metadata(bag: Path, settings: BagImportSettings, contents: _BagContents) -> dict[str, Any]:
    """dataset.yaml's ``ros2_bag``: the bag, the topics, the time origin, the pairing."""
    images = contents.images
    return {
        METADATA_KEY: {
            "bag": str(bag.resolve()),
            "topics": contents.topics,
            "image_type": contents.image_type,
            "stamps": "header stamps [s] after stamp_origin",
            "stamp_origin": {"sec": contents.samples.origin // NS, "nanosec": 0},
            "orientation_source": contents.samples.mode,
            "imu_frame_id": contents.recording.imu_frame,
            "max_pairing_gap": float(settings.max_pairing_gap),
            "images_in_bag": images.count,
            "images_left_out": dict(images.left_out),
        }
    }


def _remove_written(out: Path, written: list[Path], created: bool) -> None:
    """The files of a failed import removed, and the directories it made if empty."""
    for path in written:
        path.unlink(missing_ok=True)
    for directory in (out / "images", out) if created else (out / "images",):
        with contextlib.suppress(OSError):
            directory.rmdir()  # only if empty
