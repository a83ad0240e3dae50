# Push (paper 4.1): push a 4 cm cube to a goal on the table (panda-gym's +-0.15 m ranges).
name: push
step_m: {continuous: 0.05, discrete: 0.03}
episode_steps: 60
success_threshold_m: 0.05
object_range_m: 0.15
goal_range_m: 0.15
extraneous:
  count: 1
  away_steps: 10
  back_steps: 10
  start: [5, 30]
