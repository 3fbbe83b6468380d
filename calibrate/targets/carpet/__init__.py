"""The carpet target: ArUco markers at known positions, printed 1:1 (the paper's).

``layout`` (the markers, carpet.yaml), ``pdf`` (the printable carpet and its
preview), ``detect`` (ArUco detection with refined corners), ``render`` (camera
images of the carpet), ``simulator`` (carpet sessions), ``target`` (what the
``ipmcal`` commands take from the carpet: :data:`CARPET`).
"""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
