"""The ``ipmcal`` console script, kept tiny: everything else is imported inside :func:`main`.

Ctrl-C while Python is still importing (the first second or so) ends with one
line, ``ipmcal: interrupted``, and exit code 130, as it does later.
"""

from __future__ import annotations

import sys


def main() -> int:
    """Run ``ipmcal`` on ``sys.argv[1:]``; return the exit code."""
    try:
        from calibrate.cli import main as cli_main

        return cli_main()
    except KeyboardInterrupt:
        print("ipmcal: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
