# Reach (paper 4.1): move the gripper to a visible goal. panda-gym's goal ranges around the
# table centre, lifted 5 cm so the goal is never inside the table.
name: reach
episode_steps: 50
success_threshold_m: 0.05
goal_low: [-0.15, -0.15, 0.05]
goal_high: [0.15, 0.15, 0.30]
# goal range and camera symmetric about the robot's xz plane: a policy may learn from
# mirrored frames too (eil train --mirror)
mirror_symmetric: true
extraneous:
  count: 1
  # a discrete demo goes straight to the goal and ends there (about 17 moves), and its way
  # back takes more moves than its way out: shorter legs keep its extraneous share near the
  # continuous one's
  away_steps: {continuous: 8, discrete: 4}
  back_steps: {continuous: 8, discrete: 4}
  start: [3, 25]
