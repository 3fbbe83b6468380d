"""Joint calibration of two cameras from rendered sessions: accuracy and standard errors.

For the two-camera kid-size robot (examples/robots/kidsize_two_cameras.*) and
Romeo's two front cameras (examples/robots/romeo_stereo.yaml, the URDF from
../shared/urdf/romeo), each run renders a session (``--states`` robot states,
every camera an image of each), calibrates jointly with the default offsets and
estimator, and prints per offset the error against the truth and the standard
error, jointly and for each camera alone (calibrate/assess/cameras.py), and the
largest difference between the exported URDF (yourdfpy FK) and the model.

    python tools/cameras_accuracy.py --states 150 --seeds 1,2,3

docs/calibration.md ("Several cameras") quotes its output.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from benchlib import EXAMPLES, REPO, ROBOT_FILES

ROBOTS = {
    "kidsize-two-cameras": (
        EXAMPLES / "kidsize_two_cameras.urdf", EXAMPLES / "kidsize_two_cameras.yaml", 7.0
    ),
    "romeo-stereo": (
        Path(ROBOT_FILES["romeo"][0]),
        EXAMPLES / "romeo_stereo.yaml",
        2.0,
    ),
}  # fmt: skip
#: the true offsets in the default set's order, but torso_roll (per robot) [deg]
TRUTH_DEG = (-1.2, 0.6, 0.9, 1.4, -0.5, 0.8, -0.7)


def export_error(model, offsets: dict[str, float]) -> float:  # noqa: ANN001
    """Largest |FK difference| of the exported URDF (yourdfpy) vs the model, camera frames."""
    import pinocchio as pin
    import yourdfpy

    from robot_description.export import export_calibrated_urdf

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "calibrated.urdf"
        export_calibrated_urdf(model, offsets, path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reference = yourdfpy.URDF.load(str(path), load_meshes=False, load_collision_meshes=False)
    x = np.array([offsets[n] for n in model.offsets])
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(20):
        joints = {k: float(rng.uniform(-0.5, 0.5)) for k in model.joint_names}
        pin.framesForwardKinematics(model.model, model.data, model.configuration(joints, x)[0])
        reference.update_cfg(joints)
        for spec in model.config.camera_specs:
            expected = model.data.oMf[model.frame_id(spec.frame)].homogeneous
            actual = reference.get_transform(spec.frame, reference.base_link)
            worst = max(worst, float(np.abs(actual - expected).max()))
    return worst


def run_one(name: str, states: int, seed: int) -> None:
    from calibrate.pipeline import CalibrationSettings, calibrate_dataset
    from calibrate.simulation.settings import SimulationSettings, default_camera
    from calibrate.targets.carpet.simulator import simulate
    from robot_description.model import RobotModel

    urdf, config, torso_roll = ROBOTS[name]
    model = RobotModel.load(urdf, config)
    truth = {n: math.radians(v) for n, v in zip(model.offsets, (torso_roll, *TRUTH_DEG), strict=True)}
    start = time.perf_counter()
    simulation = simulate(
        model, truth, SimulationSettings(n_frames=states, seed=seed, render=True),
        cameras={c: default_camera() for c in model.camera_names},
    )  # fmt: skip
    rendered = time.perf_counter() - start
    dataset = dataclasses.replace(simulation.dataset, root=REPO)
    run = calibrate_dataset(dataset, CalibrationSettings(robot=urdf, config=config))
    se = dict(zip(run.problem.offsets, run.selfcheck.uncertainty.standard_errors, strict=True))
    print(
        f"\n{name}, seed {seed}: {states} states x {len(model.camera_names)} cameras, "
        f"{len(dataset.detections)} detections (render {rendered:.0f} s); "
        f"export max |FK difference| {export_error(model, run.offsets):.1e}"
    )
    header = f"{'offset':<22}{'error [deg]':>12}{'joint s.e.':>12}"
    header += "".join(f"{c.name + ' alone s.e.':>18}" for c in run.cameras)
    print(header)
    for offset, value in run.result.offsets.items():
        row = f"{offset:<22}{math.degrees(value - truth[offset]):>+12.4f}"
        row += f"{math.degrees(se[offset]):>12.4f}"
        for camera in run.cameras:
            alone = dict(zip(camera.alone_offsets, camera.alone_standard_errors, strict=True))
            row += f"{math.degrees(alone[offset]):>18.4f}" if offset in alone else f"{'-':>18}"
        print(row)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=150)
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    args = parser.parse_args()
    for name in args.robots.split(","):
        if not ROBOTS[name][0].is_file():
            print(f"{name}: skipped, {ROBOTS[name][0]} not found")
            continue
        for seed in (int(s) for s in args.seeds.split(",")):
            run_one(name, args.states, seed)


if __name__ == "__main__":
    main()
