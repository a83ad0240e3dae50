# Stir (paper 4.1): enter the bowl, then circle its centre (radius 0.1 m, 0.07 rad a step).
# Success: mean deviation from the orbit after entering it < success_threshold_m, and at
# least min_swept_rad of the orbit covered.
name: stir
step_m: {continuous: 0.05, discrete: 0.025}
episode_steps: 50
success_threshold_m: 0.05
orbit_radius_m: 0.10
angular_step_rad: 0.07
min_swept_rad: 1.5
# Every demo starts stirring at the orbit point nearest the robot (pi) and goes the same way
# round, so task progress (the angle swept) shows in a single frame: with a random start
# angle the same image is early in one demo and late in another, and no frame embedding can
# align them.
start_angle_rad: [3.141592653589793, 3.141592653589793]
extraneous:
  count: 1
  away_steps: 8
  back_steps: 8
  start: [15, 38]
