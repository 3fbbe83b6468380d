"""Calibration on the soccer field from its white lines, without the carpet.

One concept per module:

- ``model``: the field (lines as segments, the centre circle, marks, crossings,
  goal posts) from a ``field.yaml``; the bundled RoboCup fields;
- ``placement``: where the robot stands (named placements);
- ``render``: the field as the robot's camera sees it;
- ``detect``: white line points on green in raw images, ``line_points.csv``;
  ``crossings``: their L/T/X crossings;
- ``session``: a field dataset (dataset + field + line points);
- ``problem``: residuals = distance of each line point's ground position to the
  nearest field line, with the placement parameters;
- ``solve``: the staged ICP-like solve with the point target's solvers;
  ``selfcheck`` and ``cameras``: its assessments; ``run``: the record,
  calibration.yaml and the summary; ``report``: report.md and the points on the
  field drawing;
- ``simulate``: simulated field sessions; ``defaults``: their length and lean;
- ``target``: what the ``ipmcal`` commands take from the field (:data:`FIELD`).
"""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
