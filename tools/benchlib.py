"""Shared pieces of the benchmark scripts: single-core setup and docs/benchmarks.md sections."""

from __future__ import annotations

import os
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH_FILE = REPO / "docs" / "benchmarks.md"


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
    from robot_description.fileio import atomic_write_text

    begin, end = f"<!-- bench:{section} -->", f"<!-- /bench:{section} -->"
    block = f"{begin}\n{body}\n{end}"
    text = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.DOTALL)
    if pattern.search(text):
        text = pattern.sub(lambda _m: block, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    atomic_write_text(path, text)
