# RoboCup Standard Platform League field (the field since the 2020 rules: goal area
# and penalty area). Lengths to the centres of the lines, as the SPL rule book's
# Figure 1 says ("measurements on this diagram are made to the center of lines").
# Verified: field 9000 x 6000 mm, line width 50 mm, penalty mark size 100 mm,
# penalty mark distance 1300 mm, centre circle diameter 1500 mm, border strip 700 mm
# (SPL Rule Book 2014, Figure 1; the same in the later books), and the x positions
# of goal area (600 mm) and penalty area (1650 mm) lines from the goal line (B-Human's
# "indoor SPL field 2020" field configuration, lines specified by their centres).
# NOT verified here (no network, rule book PDF not readable): the goal area width
# 2200 mm and the penalty area width 4000 mm (from the 2020+ rule books as remembered),
# goal width 1500 mm (between post centres 1600 mm - 100 mm), post diameter 100 mm,
# goal height 800 mm. A team whose field differs edits this file.
format: ipm-calibration-field
version: 1
name: spl
source: "RoboCup SPL Rule Book 2014 Figure 1 and 2020+ field (B-Human field configuration 2020); widths of goal/penalty area not verified"
measured_to: line_centres
dimensions:
  field_length: 9.0
  field_width: 6.0
  goal_depth: 0.5
  goal_width: 1.5
  goal_area_length: 0.6
  goal_area_width: 2.2
  penalty_mark_distance: 1.3
  centre_circle_diameter: 1.5
  border_strip_width: 0.7
  penalty_area_length: 1.65
  penalty_area_width: 4.0
  line_width: 0.05
  penalty_mark_size: 0.1
  goal_post_diameter: 0.1
  goal_height: 0.8
