# RoboCup Humanoid League KidSize field.
# Numbers: the dimensions A..K of Law 1 (Humanoid League Laws of the Game 2021), as
# coded in the Humanoid TC's Webots field model (github.com/RoboCup-Humanoid-TC/webots,
# projects/samples/contests/robocup/protos/RobocupSoccerField.proto, "Official soccer
# field dimensions from RoboCup 2021", size "kid"). That model measures lengths to the
# outer edges of the lines; the keys below are the same numbers (converted to the
# lines' centres by the loader, see docs/field.md). The rule book PDF itself could not
# be read here (no network): a team whose field differs edits this file.
format: ipm-calibration-field
version: 1
name: kidsize
source: "RoboCup Humanoid League Laws of the Game 2021, Law 1 (via the Humanoid TC Webots field model, size kid)"
measured_to: outer_edges
dimensions:
  field_length: 9.0             # A
  field_width: 6.0              # B
  goal_depth: 0.6               # C
  goal_width: 2.6               # D
  goal_area_length: 1.0         # E
  goal_area_width: 3.0          # F
  penalty_mark_distance: 1.5    # G (to the mark's centre)
  centre_circle_diameter: 1.5   # H (inner edge of the circle's line)
  border_strip_width: 1.0       # I
  penalty_area_length: 2.0      # J
  penalty_area_width: 5.0       # K
  line_width: 0.05
  penalty_mark_size: 0.1        # not in the rules (the Webots model's choice)
  goal_post_diameter: 0.1       # not verified against the rule text
  goal_height: 1.2              # not verified against the rule text
