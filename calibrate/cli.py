"""The ``ipmcal`` command line: ``main(argv)`` is the entry point (testable).

Each subcommand lives in ``calibrate.commands.<name>`` and provides
``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from robot_description.exceptions import IpmcalError
from robot_description.xacro import set_package_paths

#: Subcommand name -> module under calibrate.commands.
COMMANDS: dict[str, str] = {
    "demo": "demo",
    "robot": "robot",
    "apply": "apply",
    "simulate": "simulate",
    "carpet": "carpet",
    "detect": "detect",
    "ipm": "ipm_cmd",
    "calibrate": "calibrate_cmd",
    "report": "report",
    "from-bag": "from_bag",
}

log = logging.getLogger("ipmcal")

#: ``--package-path DIR``: where ``$(find pkg)`` and ``package://pkg`` of xacro files are looked up.
_PACKAGE_PATH_OPTION = dict(
    action="append",
    default=None,
    metavar="DIR",
    help="a ROS package, or a folder with packages below it, for $(find pkg) and package:// "
    "in xacro files (repeatable; searched before ROS_PACKAGE_PATH and AMENT_PREFIX_PATH)",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="ipmcal",
        description="Calibrate the inverse perspective mapping of a humanoid robot.",
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)"
    )
    parser.add_argument("--package-path", dest="package_path", **_PACKAGE_PATH_OPTION)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"calibrate.commands.{module_name}")
        command_parser = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command_parser)
        # also after the subcommand; its own dest, since a subparser's default would
        # overwrite the value given before the subcommand
        command_parser.add_argument(
            "--package-path", dest="package_path_after", **_PACKAGE_PATH_OPTION
        )
        command_parser.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ipmcal`` with ``argv`` (default: sys.argv[1:]); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(list(argv) if argv is not None else None)
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        # set on every call: main() runs many times in one process (tests)
        after = getattr(args, "package_path_after", None) or []
        set_package_paths([*(args.package_path or []), *after])
        return int(args._run(args))
    except IpmcalError as error:
        print(f"ipmcal {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ipmcal: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
