"""The ``ipmcal`` command line: one module per subcommand in ``commands/``, each thin:
parse the arguments, call the library, print."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
