"""Are the reported standard errors honest? The spread of (calibrated - true) / s.e.

For each seed, a simulated session (paper-like truth, fresh noise) is
calibrated two ways: the default (a robust fit over every detection with a
ground point) and with the outlier rule in the fit (``rule_in_fit=True``: the
robust fit on the paper's 2-sigma rule's inliers). Each fit's standard errors are computed as calibrate reports them
(:func:`calibrate.assess.selfcheck.run_uncertainty`: time blocks of
``EKF_BLOCK_SECONDS`` with ``--orientation imu``, robot states otherwise);
``--blocks 0,1,2``: also the default fit's with those time blocks [s] (0: one
robot state per cluster).

Over the seeds, per offset:

- ``std z``: the standard deviation of ``z = (calibrated - true) / s.e.``.
  1.0 when the standard errors are honest *and* their degrees of freedom
  large; the reported s.e. carry the small-sample t factor (+-3 s.e. is a
  99.73 % t interval), so with few clusters (time blocks) honest ones give
  less than 1 (0.82 at 10 degrees of freedom);
- ``std u``: the same on the normal scale: each z mapped through its own t
  distribution, ``u = Phi^-1(T_nu(z t_nu(Phi(3)) / 3))``. 1.0 when honest,
  whatever the degrees of freedom; above 1 the s.e. are too small;
- ``scatter``: the std of calibrated - true [deg] of each fit.

With 40 seeds a std is itself uncertain by about +-11 %. Prints markdown.

    python tools/se_honesty.py --robot kidsize --seeds 40 --frames 400
    python tools/se_honesty.py --robot kidsize --seeds 40 --orientation imu --blocks 0,1,2,4
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchlib import ROBOT_FILES  # noqa: E402

from calibrate.assess.selfcheck import run_loss, run_uncertainty  # noqa: E402
from calibrate.assess.uncertainty import COVERAGE_SIGMAS, Uncertainty, reported_uncertainty  # noqa: E402
from calibrate.pipeline import (
    CalibrationSettings,
    calibrate_dataset,  # noqa: E402
)
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

ROBOTS = {k: ROBOT_FILES[k] for k in ("kidsize", "op3", "wolfgang")}


def normal_scale(z: np.ndarray, dof: np.ndarray | None) -> np.ndarray:
    """(K,) reported z mapped to the normal scale through each offset's t distribution."""
    if dof is None:
        return z
    q = stats.norm.cdf(COVERAGE_SIGMAS)
    out = np.empty_like(z)
    for k, (value, nu) in enumerate(zip(z, dof, strict=True)):
        if not (np.isfinite(nu) and nu < 1e6):
            out[k] = value
            continue
        factor = stats.t.ppf(q, nu) / COVERAGE_SIGMAS
        out[k] = stats.norm.ppf(stats.t.cdf(value * factor, nu))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="kidsize")
    parser.add_argument("--seeds", type=int, default=40)
    parser.add_argument("--first-seed", type=int, default=10_000)
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--orientation", choices=("frames", "imu"), default="frames")
    parser.add_argument("--false-frac", type=float, default=0.0)
    parser.add_argument("--false-kind", default="mix")
    parser.add_argument("--blocks", default="", help="comma-separated time blocks [s] to add")
    args = parser.parse_args()
    urdf, config = ROBOTS[args.robot]
    robot = RobotModel.load(urdf, config)
    truth = paper_truth(robot.offsets)
    true_x = np.array([truth[k] for k in robot.offsets])
    blocks = [float(b) for b in args.blocks.split(",") if b.strip()]
    fits = {
        "default (every detection)": {},
        "outlier rule in the fit (before)": {"rule_in_fit": True},
    }
    z: dict[str, list[np.ndarray]] = {}
    u: dict[str, list[np.ndarray]] = {}
    dof: dict[str, list[np.ndarray]] = {}
    errors: dict[str, list[np.ndarray]] = {name: [] for name in fits}
    start = time.perf_counter()

    def add(label: str, x: np.ndarray, uncertainty: Uncertainty) -> None:
        zk = (x - true_x) / uncertainty.standard_errors
        z.setdefault(label, []).append(zk)
        u.setdefault(label, []).append(normal_scale(zk, uncertainty.degrees_of_freedom))
        if uncertainty.degrees_of_freedom is not None:
            dof.setdefault(label, []).append(uncertainty.degrees_of_freedom)

    for s in range(args.seeds):
        settings = SimulationSettings(
            n_frames=args.frames,
            orientation=args.orientation,
            seed=args.first_seed + s,
            false_positive_rate=args.false_frac,
            false_kind=args.false_kind,
        )
        sim = simulate(robot, truth, settings, robot_reference=urdf, robot_config_reference=config)
        for name, options in fits.items():
            run = calibrate_dataset(sim.dataset, CalibrationSettings(robot=urdf, config=config, **options))
            x = run.result.x
            errors[name].append(np.degrees(x - true_x))
            add(f"{name}, s.e. as reported", x, run_uncertainty(run))
            if options:
                continue
            loss, scale = run_loss(run)
            for block in blocks:
                uncertainty = reported_uncertainty(
                    run.fitted, x, loss=loss, scale=scale, block_seconds=block
                )
                label = "robot states" if block == 0 else f"time blocks of {block:g} s"
                add(f"{name}, clusters: {label}", x, uncertainty)
    seconds = time.perf_counter() - start
    print(
        f"`python tools/se_honesty.py --robot {args.robot} --seeds {args.seeds} "
        f"--first-seed {args.first_seed} --frames {args.frames} --orientation {args.orientation}"
        + (f" --false-frac {args.false_frac:g} --false-kind {args.false_kind}" if args.false_frac else "")
        + (f" --blocks {args.blocks}" if blocks else "")
        + f"` ({seconds:.0f} s)\n"
    )  # fmt: skip
    names = " | ".join(robot.offsets)
    print(f"| fit, s.e. | measure | {names} |")
    print("| --- | --- |" + " ---: |" * len(robot.offsets))
    for label in z:
        cells = {"std z": np.std(z[label], axis=0), "std u": np.std(u[label], axis=0)}
        for measure, values in cells.items():
            print(f"| {label} | {measure} | " + " | ".join(f"{v:.2f}" for v in values) + " |")
        if label in dof:
            mean = np.mean(dof[label], axis=0)
            print(f"| {label} | mean dof | " + " | ".join(f"{v:.0f}" for v in mean) + " |")
    for name, e in errors.items():
        std = np.std(e, axis=0)
        print(f"| {name} | scatter [deg] | " + " | ".join(f"{v:.4f}" for v in std) + " |")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
