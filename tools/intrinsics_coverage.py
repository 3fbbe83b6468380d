"""Do the default calibration's refined intrinsics cover the truth?

    python tools/intrinsics_coverage.py --seeds 20 --frames 150 [--first-seed 200]

Per seed: a kidsize carpet session seen through a camera whose focal lengths are
+1.5 % and principal point +6/-4 px off the dataset's (``--camera-error``), calibrated
with the defaults (the model chosen on the data). For every refined parameter: its
error against the true camera over its reported s.e. (z); then how many of the
refined parameters lie within 3 s.e., and how many sessions refined nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.pipeline import calibrate_dataset  # noqa: E402
from calibrate.simulation.camera_error import CameraError, true_camera  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

ERROR = CameraError(fx_rel=0.015, fy_rel=0.015, cx=6.0, cy=-4.0)
INDEX = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=200)
    parser.add_argument("--frames", type=int, default=150)
    args = parser.parse_args()
    robot = RobotModel.load("kidsize")
    zs: list[float] = []
    none = 0
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        settings = SimulationSettings(n_frames=args.frames, seed=seed, camera_error=ERROR)
        sim = simulate(robot, paper_truth(robot.offsets), settings)
        truth = true_camera(sim.dataset.camera, ERROR).camera_matrix
        run = calibrate_dataset(sim.dataset)
        if not run.intrinsics:
            none += 1
            print(f"seed {seed}: nothing refined")
            continue
        parts = []
        for camera in run.intrinsics:
            for name, se in camera.standard_errors.items():
                if name not in INDEX:
                    continue
                error = camera.model.camera_matrix[INDEX[name]] - truth[INDEX[name]]
                zs.append(float(error / se))
                parts.append(f"{name} {error:+.2f} px (s.e. {se:.2f}, z {error / se:+.1f})")
        print(f"seed {seed}: " + "; ".join(parts))
    z = np.abs(np.array(zs))
    print(
        f"{len(z)} refined parameters over {args.seeds - none} sessions: {int(np.sum(z <= 3))} "
        f"within 3 s.e. (largest |z| {z.max():.2f}, RMS z {np.sqrt(np.mean(z**2)):.2f}); "
        f"{none} sessions refined nothing"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
