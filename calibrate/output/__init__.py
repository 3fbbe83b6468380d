"""What a calibration gives the user: the summary, the report and its figures, the
comparison of calibrations, the recording plan."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
