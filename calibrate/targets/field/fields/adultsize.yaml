# RoboCup Humanoid League AdultSize field.
# Numbers: the dimensions A..K of Law 1 (Humanoid League Laws of the Game 2021), as
# coded in the Humanoid TC's Webots field model (github.com/RoboCup-Humanoid-TC/webots,
# projects/samples/contests/robocup/protos/RobocupSoccerField.proto, size "adult"),
# lengths to the outer edges of the lines. The rule book PDF itself could not be read
# here (no network): a team whose field differs edits this file.
format: ipm-calibration-field
version: 1
name: adultsize
source: "RoboCup Humanoid League Laws of the Game 2021, Law 1 (via the Humanoid TC Webots field model, size adult)"
measured_to: outer_edges
dimensions:
  field_length: 14.0            # A
  field_width: 9.0              # B
  goal_depth: 0.6               # C
  goal_width: 2.6               # D
  goal_area_length: 1.0         # E
  goal_area_width: 4.0          # F
  penalty_mark_distance: 2.1    # G
  centre_circle_diameter: 3.0   # H
  border_strip_width: 1.0       # I
  penalty_area_length: 3.0      # J
  penalty_area_width: 6.0       # K
  line_width: 0.05
  penalty_mark_size: 0.1        # not in the rules (the Webots model's choice)
  goal_post_diameter: 0.1       # not verified against the rule text
  goal_height: 1.8              # not verified against the rule text
