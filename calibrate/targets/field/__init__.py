"""Calibration on the soccer field from its white lines, without the carpet (issue #15).

One concept per module:

- :mod:`calibrate.targets.field.model`: the field (lines as segments, the centre circle,
  marks, crossings, goal posts) from a ``field.yaml``; the bundled RoboCup fields;
- :mod:`calibrate.targets.field.placement`: where the robot stands (named placements);
- :mod:`calibrate.targets.field.render`: the field as the robot's camera sees it;
- :mod:`calibrate.targets.field.detect`: white line points on green in raw images,
  ``line_points.csv``; :mod:`calibrate.targets.field.crossings`: their L/T/X crossings;
- :mod:`calibrate.targets.field.session`: a field dataset (dataset + field + line points);
- :mod:`calibrate.targets.field.problem`: residuals = distance of each line point's
  ground position to the nearest field line, with the placement parameters;
- :mod:`calibrate.targets.field.run`: the ICP-like solve with the carpet's solvers,
  standard errors and observability warnings; :mod:`calibrate.targets.field.report`:
  report.md and the points on the field drawing;
- :mod:`calibrate.targets.field.simulate`: simulated field sessions.
"""
