# Push (paper 4.1): push a 4 cm cube to a goal on the table. Ranges are +-0.12 m (panda-gym
# uses +-0.15): the pusher stands 5 cm behind the cube, and with +-0.15 a cube that slides a
# few cm past a goal near the workspace edge (x = 0.30 m) cannot be pushed back.
name: push
step_m: {continuous: 0.05, discrete: 0.03}
episode_steps: 60
success_threshold_m: 0.05
object_range_m: 0.12
goal_range_m: 0.12
extraneous:
  count: 1
  away_steps: 10
  back_steps: 10
  start: [5, 30]
# A low camera in front of the table, not the other tasks' (which see the whole table from
# above: there the 4 cm cube is 2-3 pixels of an 84 px image, mostly hidden behind the
# gripper). From here it is seen beside the gripper while it is pushed.
camera:
  eye: [1.1, 0.0, 0.5]
  target: [0.46, 0.0, 0.0]
  fov_deg: 45
