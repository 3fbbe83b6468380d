"""Calibration on the soccer field from its white lines, without the carpet (issue #15).

One concept per module:

- :mod:`calibrate.field.model`: the field (lines as segments, the centre circle,
  marks, crossings, goal posts) from a ``field.yaml``; the bundled RoboCup fields;
- :mod:`calibrate.field.placement`: where the robot stands (named placements);
- :mod:`calibrate.field.render`: the field as the robot's camera sees it;
- :mod:`calibrate.field.detect`: white line points on green in raw images,
  ``line_points.csv``; :mod:`calibrate.field.crossings`: their L/T/X crossings;
- :mod:`calibrate.field.session`: a field dataset (dataset + field + line points);
- :mod:`calibrate.field.problem`: residuals = distance of each line point's
  ground position to the nearest field line, with the placement parameters;
- :mod:`calibrate.field.run`: the ICP-like solve with the carpet's solvers,
  standard errors and observability warnings; :mod:`calibrate.field.report`:
  report.md and the points on the field drawing;
- :mod:`calibrate.field.simulate`: simulated field sessions.
"""
