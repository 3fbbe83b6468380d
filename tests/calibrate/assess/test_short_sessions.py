"""Short sessions are honest: with 40 frames the standard errors cover the truth.

Every test simulates the bundled kid-size robot without rendering (projected
marker centres + 0.5 px noise, per-frame encoder and orientation errors) and
calibrates with the default procedure. Coverage: in at least 90 % of 50 seeds,
*every* offset lies within 3 standard errors of the truth (with honest
standard errors about 97 %: 5 offsets, t-distributed with 10-20 dof).
"""

from __future__ import annotations

import importlib
import math
from functools import cache
from unittest import mock

import numpy as np
import pytest

from calibrate.assess.selfcheck import run_uncertainty
from calibrate.assess.uncertainty import FramesNeeded, Uncertainty
from calibrate.pipeline import fit_dataset
from calibrate.simulation.false_detections import FALSE_KINDS
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

# the module that looks the neck sweep up (both the per-frame and the continuous joints)
motion_module = importlib.import_module("calibrate.simulation.motion")

SEEDS = range(50)
N_FRAMES = 40
FALSE_RATE = 0.2
#: the simulator's kinds of false detection
KINDS = FALSE_KINDS


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


def settings(seed: int, kind: str | None, n_frames: int = N_FRAMES) -> SimulationSettings:
    if kind is None:
        return SimulationSettings(n_frames=n_frames, seed=seed)
    extra = {"false_kind": kind} if "false_kind" in SimulationSettings.__dataclass_fields__ else {}
    return SimulationSettings(n_frames=n_frames, seed=seed, false_positive_rate=FALSE_RATE, **extra)


def session(
    seed: int, kind: str | None, n_frames: int = N_FRAMES
) -> tuple[np.ndarray, Uncertainty]:
    """(x - truth) [rad] and the uncertainty of one calibrated session."""
    robot = kidsize()
    truth = paper_truth(robot.offsets)
    sim = simulate(robot, truth, settings(seed, kind, n_frames))
    fit = fit_dataset(sim.dataset)  # the fit stages of calibrate: its offsets and their s.e.
    assert fit.model_choice is not None and fit.model_choice.added == (), seed
    x_true = np.array([truth[n] for n in robot.offsets])
    return fit.result.x - x_true, run_uncertainty(fit)


@pytest.mark.parametrize("kind", [None, *KINDS], ids=["clean", *KINDS])
def test_40_frame_standard_errors_cover_the_truth(kind) -> None:
    z = []
    for seed in SEEDS:
        error, u = session(seed, kind)
        z.append(error / u.standard_errors)
    z = np.abs(np.array(z))
    covered = np.all(z <= 3.0, axis=1)
    missed = {seed: float(z[i].max()) for i, seed in enumerate(SEEDS) if not covered[i]}
    assert covered.mean() >= 0.9, (
        f"coverage {covered.mean():.2f}; seed: largest |error|/s.e. {missed}"
    )
    # not by standard errors so large that nothing is learnt: |z| spreads like a unit normal
    assert 0.6 < float(np.sqrt(np.mean(z**2))) < 1.3, np.sqrt(np.mean(z**2, axis=0))


def repeated_sweep(block: int):  # noqa: ANN201
    """A patch of the simulator's neck sweep: its ``block``-frame sweep, repeated."""
    sweep = motion_module.neck_sweep

    def repeated(robot, n_frames, rng, stance, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        assert n_frames % block == 0
        parts = [
            sweep(
                robot,
                block,
                rng,
                {k: v[i * block : (i + 1) * block] for k, v in stance.items()},
                *args,
                **kwargs,
            )  # fmt: skip
            for i in range(n_frames // block)
        ]
        if isinstance(parts[0], dict):
            return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return tuple(np.concatenate(c) for c in zip(*parts, strict=True))

    return mock.patch.object(motion_module, "neck_sweep", repeated)


def test_frames_needed_follows_the_measured_scaling() -> None:
    """40 frames predict the errors of 160 frames of the same sweep (the 40-frame sweep 4x)."""
    seeds = range(30)
    short = [session(seed, None)[1] for seed in seeds]
    with repeated_sweep(N_FRAMES):
        long = [session(100 + seed, None, 4 * N_FRAMES) for seed in seeds]
    errors_long = np.sqrt(np.mean([e**2 for e, _ in long], axis=0))  # (K,) measured
    # the 40-frame sandwich s.e., scaled by sqrt(40 / 160), predicts the 160-frame errors
    predicted = np.sqrt(np.mean([u.sandwich_standard_errors**2 for u in short], axis=0)) / 2
    ratio = predicted / errors_long
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio  # 30 seeds: +-15 % noise each
    # the target that 160 frames just reach (3 x their largest RMS error): frames needed ~ 160
    target_deg = 3.0 * math.degrees(errors_long.max())
    needed = np.median([u.frames_needed(target_deg).frames for u in short])
    assert 0.6 * 4 * N_FRAMES <= needed <= 1.6 * 4 * N_FRAMES, needed


def test_frames_needed_message() -> None:
    _, u = session(0, None)
    needed = u.frames_needed()
    assert isinstance(needed, FramesNeeded) and not needed.met
    worst = int(np.argmax(u.standard_errors))
    assert needed.offset == u.offsets[worst]
    assert needed.standard_error == pytest.approx(u.standard_errors[worst])
    assert needed.n_frames == N_FRAMES and needed.more == needed.frames - N_FRAMES
    # 3 s.e. at the needed frames: the largest s.e. shrinks by sqrt(frames)
    shrunk = (
        3 * math.degrees(u.sandwich_standard_errors.max()) * math.sqrt(N_FRAMES / needed.frames)
    )
    assert shrunk <= 0.02 + 1e-9
    text = needed.message
    assert text.startswith(f"standard errors: {needed.offset} ")
    assert f"{math.degrees(needed.standard_error):.3f} deg is the largest" in text
    assert (
        "more frames (same sweep, 40 now) would bring every offset below 0.02 deg (3 s.e.)" in text
    )
    more = int(text.split("about ")[1].split(" more")[0])
    assert needed.more <= more <= 1.1 * needed.more  # rounded up to two digits
    mapping = needed.to_mapping()
    assert mapping["frames_needed"] == needed.frames and mapping["target_deg"] == 0.02
    # a generous target is met already
    easy = u.frames_needed(target_deg=1.0)
    assert easy.met and easy.more == 0 and "every offset is within 1 deg (3 s.e.)" in easy.message


if __name__ == "__main__":  # the measurement behind docs/report.md
    import argparse

    parser = argparse.ArgumentParser(description="coverage of the s.e. in 40-frame sessions")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=len(SEEDS))
    args = parser.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for kind in (None, *KINDS):
        z, z_plain = [], []
        for seed in seeds:
            error, u = session(seed, kind)
            z.append(np.abs(error) / u.standard_errors)
            z_plain.append(np.abs(error) / u.sandwich_standard_errors)
        z, z_plain = np.array(z), np.array(z_plain)
        print(
            f"{kind or 'clean':10s} seeds {seeds.start}-{seeds.stop - 1}: every offset within "
            f"3 s.e. in {np.mean(np.all(z <= 3, axis=1)):.0%} (CR3 without the t factor: "
            f"{np.mean(np.all(z_plain <= 3, axis=1)):.0%}); RMS |error|/s.e. "
            + " ".join(f"{v:.2f}" for v in np.sqrt(np.mean(z**2, axis=0)))
        )
