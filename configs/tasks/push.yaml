# Push (paper 4.1): push a 4 cm cube to a goal on the table. Ranges are +-0.12 m (panda-gym
# uses +-0.15): the pusher stands 5 cm behind the cube, and with +-0.15 a cube that slides a
# few cm past a goal near the workspace edge (x = 0.30 m) cannot be pushed back.
name: push
step_m: {continuous: 0.05, discrete: 0.03}
episode_steps: 60
# the push, 2.5 cm a step (the default 1.2 cm): a demo gets the cube within the 5 cm of
# success in at most 37 steps (54 before) and 47 steps in all (eight of forty ran to the
# 60-step limit before), which leaves a clone slower than its expert time within the 72
# steps of an evaluation. Its Oracle (gripper position, 40 perfect demos): 64.7 -> 77.3 %.
push_speed_m: 0.025
success_threshold_m: 0.05
object_range_m: 0.12
goal_range_m: 0.12
extraneous:
  count: 1
  # a continuous demo pushes 2.5 cm a step and is over in about 32 steps: 6 + 6 keep its
  # extraneous share near the paper's (10 + 10 gave 39 %)
  away_steps: {continuous: 6, discrete: 10}
  back_steps: {continuous: 6, discrete: 10}
  start: [5, 30]
# A low camera in front of the table, not the other tasks' (which see the whole table from
# above: there the 4 cm cube is 2-3 pixels of an 84 px image, mostly hidden behind the
# gripper). From here it is seen beside the gripper while it is pushed. A 32 degree lens
# (45 before) gives the cube and the goal half as many pixels again, and the table near
# the camera, where nothing stands, less.
camera:
  eye: [1.1, 0.0, 0.5]
  target: [0.46, 0.0, 0.04]
  fov_deg: 32
# ranges and camera symmetric about the robot's xz plane (eil train --mirror)
mirror_symmetric: true
