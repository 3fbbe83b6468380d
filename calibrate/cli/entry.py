"""The ``ipmcal`` console script, kept tiny: everything else is imported inside :func:`main`.

Ctrl-C while Python is still importing (the first second or so) ends with one
line, ``ipmcal: interrupted``, and exit code 130, as it does later. Output
piped into a command that stops reading (``ipmcal robot | head -3``) ends
quietly.
"""

from __future__ import annotations

import os
import sys


def main() -> int:
    """Run ``ipmcal`` on ``sys.argv[1:]``; return the exit code."""
    try:
        from calibrate.cli.program import main as cli_main

        return cli_main()
    except KeyboardInterrupt:
        print("ipmcal: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away: no traceback, and none at exit when Python flushes stdout
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
