"""The ``ipmcal`` subcommands: each provides ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``; none imports another."""
