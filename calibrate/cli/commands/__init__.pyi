"""The ``ipmcal`` subcommands (imported by name: :data:`calibrate.cli.program.COMMANDS`)."""

__all__: list[str] = []
