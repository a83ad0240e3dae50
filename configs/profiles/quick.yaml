# quick: the whole pipeline on this 2-core CPU machine in about 30 minutes a task (seed 0
# from a clean clone: Push 31.2, Reach 32.1, Stir 30.1, each partly beside other work); its
# one encoder takes 11-14 minutes of it, each of the three policies 4-5.
# The light conv backbone stands in for ResNet-18 (the paper profile uses ResNet-18).
name: quick
collect:
  episodes: 40          # the authors' 40 training demos
  perfect_episodes: 40  # the Oracle's demos
  heldout_episodes: 16  # perfect demos that validate the encoder
  image_size: 84
  action_space: continuous
  workers: 2
# the paper's pure action-conditioned TCC (no auxiliary, no temporal head) with the gripper
# state as an input (the paper's psi_I,A,S), in eil's default batches (8 videos x 32
# frames), the action's length kept and lr 1e-3 (eil's defaults): the one recipe for every
# task and action space (issues 17 and 18; measured in docs/results.md, "One recipe over
# tasks and action spaces"). The gripper state because, without labels, it orders held-out
# perfect demos best: tau 0.84 / 0.51 / 0.99 on Reach / Push / Stir seed 0, psi_I,A 0.48 /
# 0.26 / 0.99 (docs/profiles.md). The per-task encoders this profile offered before
# (auxiliary targets, a GRU head) each cost an encoder's training and were each picked by
# the label metrics of one dataset
embed:
  backbone: conv
  inputs: image-action-state
  steps: 1500
align:
  # a bounded look-ahead, as long as the longest extraneous stretch of Reach and Stir (20
  # and 19 frames) and under a third of a demo: unbounded, a walk can jump far ahead on a
  # near match and the stop rule then ends it early
  lookahead: 20
# the same sets of UVA options for every task, each over `align` above; eil keeps the one
# with the best label-free score (eil/align/choose.py), so no task's section picks its own.
# Per-demo normalisation, walks without a stop rule or without a look-ahead bound, a
# near-tie rule, and each of those with the frames a slow demo's walk skips kept
# (keep_short_jumps): the 16 UVA runs take under half a minute here. Beside them the demos'
# returns (eil/align/returns.py: the stretches after which the gripper is back where it
# was, found from its path, no labels), dropped with every other frame kept, or cut out
# before the walk: an excursion that goes and comes back along the task's own moves looks
# like the task to the encoder and to UVA, not to the gripper's path
align_candidates:
  - {}
  - {normalize: demo}
  - {stop_ratio: null}
  - {lookahead: null, stop_ratio: null}
  - {tie_ratio: 0.5}
  - {normalize: demo, tie_ratio: 0.5}
  - {stop_ratio: null, tie_ratio: 0.5}
  - {lookahead: null, stop_ratio: null, tie_ratio: 0.5}
  - {keep_short_jumps: true}
  - {normalize: demo, keep_short_jumps: true}
  - {stop_ratio: null, keep_short_jumps: true}
  - {lookahead: null, stop_ratio: null, keep_short_jumps: true}
  - {tie_ratio: 0.5, keep_short_jumps: true}
  - {normalize: demo, tie_ratio: 0.5, keep_short_jumps: true}
  - {stop_ratio: null, tie_ratio: 0.5, keep_short_jumps: true}
  - {lookahead: null, stop_ratio: null, tie_ratio: 0.5, keep_short_jumps: true}
  - {returns: only}
  - {returns: cut}
policy:
  backbone: conv
  # the same number of updates for BC, EIL and the Oracle (about 80 epochs of the Oracle's
  # 36 training demos)
  steps: 4500
  batch_size: 32
rl:
  # environment steps of the RL baseline (eil run --methods ...,rl; SB3's SAC, or PPO for
  # the six moves), within the 15 minutes a seed issue 19 allows on this CPU
  steps: 20000
rilco:
  # environment steps of RIL-Co (eil run --methods ...,rilco; SB3's PPO with the
  # co-pseudo-labelled discriminators' reward): with no images to embed they are cheap
  # (6.4 minutes here), and PPO needs them: on seed 0's Reach demos 5.3 % after 20 000,
  # 68.7 % after 100 000 (docs/results.md)
  steps: 100000
eval:
  episodes: 50
  seeds: 3
  videos: 2
spaces:
  discrete:
    policy:
      # the gripper's position as an input with the six moves (eil run --action-space
      # discrete), the Oracle from 40 perfect demos with it and without: Stir 100 % / 70 %
      # (without, it stops coming down a move early and circles above the orbit: the camera
      # shows height poorly), Push 36.7 % / 33.3 %, Reach 82.7 % / 93.3 % (the same demos;
      # one training seed each). One setting for every task, as issue 17 asks: the better
      # on the whole (docs/results.md)
      use_state: true
      state_velocity: false
      # mirrored frames too (eil train --mirror): a mirrored demo is another demo where the
      # scene, its camera and the expert are symmetric about the robot's xz plane, as
      # Reach's and Push's are; the run drops it, saying so, for demos that do not declare
      # it (Stir's turning sense, a real camera's). The discrete Oracle from 40 perfect
      # demos with the position: Reach 97.3 % with them, 82.7 % without (seed 0's demos,
      # one training seed), and 83.3 % with them on seed 1's, which nothing was tuned on
      # (the whole pipeline: reach-quick-discrete-mirror-s1), all with a goal sphere of
      # 2.5 cm; with today's 4 cm one, 97.3 and 98.7 % with them; Push below
      mirror: true
tasks:
  stir:
    policy:
      # the gripper's position as an input: the camera shows the gripper's height poorly, and
      # the Oracle from 40 perfect demos (seed 0's) without it stops short of the orbit and
      # circles 2-3 cm off it: 72.7 % without, 100.0 % with. Reach's does worse with it
      # (99.3 % without, 92.0 % with, on seed 0's perfect demos), so it is set per task
      # (docs/results.md)
      use_state: true
      state_velocity: false
  push:
    policy:
      # the gripper's position as an input (the paper's Table 3 has policies with and
      # without the gripper state): the Oracle from 40 perfect demos succeeds in 54 % with
      # it, 36 % without, 10 % with position and velocity (velocity lets a clone copy its
      # last action); measured with demos that held still to the end (docs/results.md)
      use_state: true
      state_velocity: false
      # a shallower random crop: a Push policy reads where to stand from where the cube and
      # the goal are in the image, and a deep crop moves them by centimetres. Oracle, 40
      # perfect demos (one training seed each, 3 x 50 episodes): crop 0.8 78.0 %, 0.95
      # 87.3 %, 1 (colour jitter only) 56.7 % (docs/results.md)
      crop_scale: 0.95
      # mirrored frames (eil train --mirror; the scene, its camera and both experts are
      # symmetric about the robot's xz plane, so a mirrored demo is another demo) lift the
      # discrete Oracle from 40 perfect demos to 64.6 % (73.3 / 61.3 / 59.3, three training
      # seeds) from 38.0 % (56.0 / 32.7 / 25.3), with the across-first expert before (with
      # today's along-first one, 74.0 / 71.3 % on run seeds 0 / 1); the continuous one
      # 90.0 / 90.0 % with them (two seeds), 84.7-92.7 % (four) without, and with lr 3e-4
      # 80.7 % (crop 0.8) and 86.0 % (crop 0.95) with them (docs/results.md,
      # docs/measured/discrete-push-study.md). Where the demos allow it, as for discrete
      # actions above
      mirror: true
      # a higher learning rate: the same Oracle with 3e-4 succeeds in 87.3 % after 4500
      # updates (84.0 % after 9000: it plateaus), with 1e-3 in 91.3 % (2000 updates: 55.3 %
      # with 3e-4, 76.7 % with 1e-3)
      lr: 1.0e-3
