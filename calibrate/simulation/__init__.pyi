"""Simulated sessions shared by every target: robot motion, IMU and joint streams,
projection of known ground points, false detections, the dataset and its writer."""

from calibrate.simulation.assembly import frame_table, lean_metadata, simulated_dataset
from calibrate.simulation.camera_error import (
    CameraError,
    parse_camera_error,
    true_camera,
    true_cameras,
)
from calibrate.simulation.false_detections import FALSE_KINDS, add_false_detections
from calibrate.simulation.imaging import Exposure, expose, ray_grid
from calibrate.simulation.imu import imu_track, record_imu
from calibrate.simulation.joints import (
    STANCES,
    joint_limits,
    sweep_joints,
    torso_axis,
    waist_joints,
)
from calibrate.simulation.lean import LEAN_PERIODS_S, add_lean, lean_angles, lean_joints
from calibrate.simulation.motion import (
    ContinuousMotion,
    JointTrajectory,
    StreamJoints,
    continuous_joints,
    exposure_stamps,
    frame_joints,
    session_joints,
)
from calibrate.simulation.projection import (
    KnownPoints,
    project_known_points,
    project_points,
    sightings_of,
    with_pixel_noise,
)
from calibrate.simulation.recording import (
    RobotRecording,
    record_session,
    true_model,
    truth_of_selection,
)
from calibrate.simulation.rolling_shutter import (
    EXACT_TOLERANCE_PX,
    ShutterPoses,
    project_rolling,
)
from calibrate.simulation.session import Simulation
from calibrate.simulation.settings import LEAN_LIMIT_DEG, SimulationSettings, default_camera
from calibrate.simulation.sightings import TRUE_KIND, Sightings, detections_of, merge_sightings
from calibrate.simulation.sweep import (
    Serpentine,
    SweepCurve,
    camera_depression,
    continuous_sweep,
    feet_level_quaternions,
    neck_sweep,
)
from calibrate.simulation.torso import feet_to_torso_track, lean_torso_track, torso_track
from calibrate.simulation.truth import (
    INTRINSICS_KEY,
    PAPER_TRUTH_DEG,
    TRUTH_FILE,
    intrinsics_entry,
    paper_truth,
    random_truth,
    read_true_intrinsics,
    read_truth,
    read_truth_mapping,
    true_intrinsics,
    truth_path,
)
from calibrate.simulation.writer import SIMULATION_FILES, write_simulated_dataset, write_simulation

__all__ = [
    "EXACT_TOLERANCE_PX",
    "FALSE_KINDS",
    "INTRINSICS_KEY",
    "LEAN_LIMIT_DEG",
    "LEAN_PERIODS_S",
    "PAPER_TRUTH_DEG",
    "SIMULATION_FILES",
    "STANCES",
    "TRUE_KIND",
    "TRUTH_FILE",
    "CameraError",
    "ContinuousMotion",
    "Exposure",
    "JointTrajectory",
    "KnownPoints",
    "RobotRecording",
    "Serpentine",
    "ShutterPoses",
    "Sightings",
    "Simulation",
    "SimulationSettings",
    "StreamJoints",
    "SweepCurve",
    "add_false_detections",
    "add_lean",
    "camera_depression",
    "continuous_joints",
    "continuous_sweep",
    "default_camera",
    "detections_of",
    "expose",
    "exposure_stamps",
    "feet_level_quaternions",
    "feet_to_torso_track",
    "frame_joints",
    "frame_table",
    "imu_track",
    "intrinsics_entry",
    "joint_limits",
    "lean_angles",
    "lean_joints",
    "lean_metadata",
    "lean_torso_track",
    "merge_sightings",
    "neck_sweep",
    "paper_truth",
    "parse_camera_error",
    "project_known_points",
    "project_points",
    "project_rolling",
    "random_truth",
    "ray_grid",
    "read_true_intrinsics",
    "read_truth",
    "read_truth_mapping",
    "record_imu",
    "record_session",
    "session_joints",
    "sightings_of",
    "simulated_dataset",
    "sweep_joints",
    "torso_axis",
    "torso_track",
    "true_camera",
    "true_cameras",
    "true_intrinsics",
    "true_model",
    "truth_of_selection",
    "truth_path",
    "waist_joints",
    "with_pixel_noise",
    "write_simulated_dataset",
    "write_simulation",
]
