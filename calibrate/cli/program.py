"""The ``ipmcal`` command line: ``main(argv)`` is the entry point (testable).

Each subcommand lives in ``calibrate.cli.commands.<name>`` and provides
``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``. The
command modules import their heavy dependencies (Pinocchio, OpenCV, SciPy,
matplotlib) inside ``add_arguments`` and ``run`` only, and :func:`main` adds
the arguments of the one subcommand on the command line only, so that
``ipmcal --help`` starts in a fraction of a second. The console script is
:func:`calibrate.cli.entry.main` (Ctrl-C during the imports: one line, exit 130).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import signal
import sys
import threading
from collections.abc import Collection, Sequence

from robot_description.plumbing.errors import IpmcalError

#: Subcommand name -> module under calibrate.cli.commands.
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
    "compare": "compare",
    "plan": "plan",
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


def package_version() -> str:
    """The installed ipmcal version (package metadata), ``unknown`` when not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ipmcal")
    except PackageNotFoundError:
        return "unknown"


class _VersionAction(argparse.Action):
    """``--version``: print ``ipmcal X.Y.Z`` and exit 0 (metadata read only when asked)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(
            option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, nargs=0, **kwargs
        )

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        print(f"ipmcal {package_version()}")
        parser.exit()


def _add_global_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)"
    )
    parser.add_argument("--package-path", dest="package_path", **_PACKAGE_PATH_OPTION)


def build_parser(commands: Collection[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser with every subcommand.

    ``commands``: the subcommands whose arguments are added (default: all);
    the others are listed with their help only, without importing what their
    arguments need.
    """
    parser = argparse.ArgumentParser(
        prog="ipmcal",
        description="Calibrate the inverse perspective mapping of a humanoid robot.",
    )
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")
    _add_global_arguments(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"calibrate.cli.commands.{module_name}")
        command_parser = sub.add_parser(name, help=module.HELP, description=module.HELP)
        if commands is None or name in commands:
            module.add_arguments(command_parser)
            # also after the subcommand; its own dest, since a subparser's default would
            # overwrite the value given before the subcommand
            command_parser.add_argument(
                "--package-path", dest="package_path_after", **_PACKAGE_PATH_OPTION
            )
        command_parser.set_defaults(_run=module.run)
    return parser


class _NoCommand(Exception):
    pass


class _PreParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _NoCommand(message)


def command_in(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word after the global options), if any."""
    pre = _PreParser(add_help=False)
    _add_global_arguments(pre)
    try:
        _, rest = pre.parse_known_args(list(argv))
    except _NoCommand:
        return None
    return next((word for word in rest if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ipmcal`` with ``argv`` (default: sys.argv[1:]); return the exit code."""
    argv = list(argv) if argv is not None else sys.argv[1:]
    command = command_in(argv)
    parser = build_parser(() if command is None else (command,))
    try:
        args = parser.parse_args(argv)
    except IpmcalError as error:  # from an option's type (--offsets): one line, like argparse
        print(f"ipmcal {command or ''}: error: {error}".replace(" :", ":"), file=sys.stderr)
        return 2
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    # SIGTERM unwinds like Ctrl-C: the finally blocks remove temporary files and folders
    previous = _terminate_as_interrupt()
    try:
        from robot_description.xacro import set_package_paths

        # set on every call: main() runs many times in one process (tests)
        after = getattr(args, "package_path_after", None) or []
        set_package_paths([*(args.package_path or []), *after])
        return int(args._run(args))
    except IpmcalError as error:
        print(f"ipmcal {args.command}: error: {plain_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as interrupt:
        print("ipmcal: interrupted", file=sys.stderr)
        return 143 if isinstance(interrupt, Terminated) else 130
    except ImportError as error:
        # a signal during a C extension's first import (matplotlib's Agg renderer, at the
        # report's first figure) comes out as ImportError('initialization failed') raised
        # from the interrupt: the same interrupt, not a broken install
        interrupt = _interrupt_behind(error)
        if interrupt is None:
            raise
        print("ipmcal: interrupted", file=sys.stderr)
        return 143 if isinstance(interrupt, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


#: numpy 2's scalar reprs (``np.float64(5.0)``, ``np.int64(3)``): a message shows the number
_NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|bool|str)_?\d*\(([^()]*)\)")


def plain_message(error: BaseException) -> str:
    """The one line printed for ``error``: numpy scalar reprs shown as plain numbers, and
    never more than one line (a last guard; messages are written as one line)."""
    text = _NUMPY_REPR.sub(r"\1", str(error))
    return " ".join(text.split()) if "\n" in text else text


class Terminated(KeyboardInterrupt):
    """Raised by SIGTERM while :func:`main` runs (exit code 143)."""


def _interrupt_behind(error: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (or Terminated) ``error`` was raised from, if any."""
    seen: set[int] = set()
    cause: BaseException | None = error
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def _terminate_as_interrupt() -> signal.Handlers | None:
    """Install the SIGTERM handler (main thread only); the previous handler, to restore."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    return signal.SIG_DFL if previous is None else previous


if __name__ == "__main__":
    sys.exit(main())
