"""Shared pieces of the benchmark scripts: single-core setup and docs/benchmarks.md sections."""

from __future__ import annotations

import os
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH_FILE = REPO / "docs" / "benchmarks.md"
#: the third-party URDFs: ../shared beside the repository (/work/main), or beside the
#: worktrees' folder (/work/wt/NAME)
SHARED_URDF = next(
    (p / "shared" / "urdf" for p in (REPO.parent, REPO.parents[1]) if (p / "shared").is_dir()),
    REPO.parent / "shared" / "urdf",
)
EXAMPLES = REPO / "examples" / "robots"
#: robot key -> (URDF, robot config) as the scripts pass them (the bundled kidsize: its
#: name and no config); the third-party files may be absent
ROBOT_FILES: dict[str, tuple[str, str | None]] = {
    "kidsize": ("kidsize", None),
    "op3": (str(SHARED_URDF / "robotis_op3/robotis_op3.urdf"), str(EXAMPLES / "robotis_op3.yaml")),
    "wolfgang": (str(SHARED_URDF / "wolfgang_op/wolfgang.urdf"), str(EXAMPLES / "wolfgang.yaml")),
    "g1": (str(SHARED_URDF / "unitree_g1/g1_29dof_rev_1_0.urdf"), str(EXAMPLES / "unitree_g1.yaml")),
    "romeo": (str(SHARED_URDF / "romeo/romeo_small.urdf"), str(EXAMPLES / "romeo_stereo.yaml")),
    "two cameras": (str(EXAMPLES / "kidsize_two_cameras.urdf"), str(EXAMPLES / "kidsize_two_cameras.yaml")),
}  # fmt: skip


def single_thread_environment() -> None:
    """One thread for BLAS/OpenMP; call before importing numpy or OpenCV."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def pin_to_one_core() -> None:
    """Run this process on one core (where the OS allows it)."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def write_section(section: str, body: str, path: Path = BENCH_FILE) -> None:
    """Replace (or append) the ``<!-- bench:section -->`` block of docs/benchmarks.md atomically."""
    from robot_description.plumbing.files import atomic_write_text

    begin, end = f"<!-- bench:{section} -->", f"<!-- /bench:{section} -->"
    block = f"{begin}\n{body}\n{end}"
    text = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.DOTALL)
    if pattern.search(text):
        text = pattern.sub(lambda _m: block, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    atomic_write_text(path, text)
