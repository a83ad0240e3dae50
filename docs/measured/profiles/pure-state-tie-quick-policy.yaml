# a study profile of issues 16 and 18: pure-state-step-lr1.0e-3-tie.yaml (pure TCC
# psi_I,A,S, UVA's options with and without the tie rule, chosen without labels) with the
# quick profile's per-task policy settings (its `tasks:` section, which sets no embedding,
# temporal or alignment key), so that a whole `eil run` of it trains the policies as quick
# does; the file the docs/measured/pure-state-tie-pipeline-* runs were made with
name: pure-state-tie-quick-policy
collect:
  episodes: 40          # the authors' 40 training demos
  perfect_episodes: 40  # the Oracle's demos
  heldout_episodes: 16  # perfect demos that validate the encoder
  image_size: 84
  action_space: continuous
  workers: 2
embed:
  # TCC's batches as eil's defaults had them when these runs were made (now 8 x 32)
  batch_videos: 4
  frames: 20
  backbone: conv
  inputs: image-action-state
  steps: 1500
  aux: none
  action_norm: step
  lr: 0.001
align:
  # a bounded look-ahead, as long as the longest extraneous stretch of Reach and Stir (20
  # and 19 frames) and under a third of a demo: unbounded, a walk can jump far ahead on a
  # near match and the stop rule then ends it early
  lookahead: 20
# the same sets of UVA options for every task, each over `align` above; eil keeps the one
# with the best label-free score (eil/align/choose.py), so no task's section picks its own.
# They are the per-task settings the quick profile had (picked by the label metrics of the
# seed-0 datasets): Reach's per-demo normalisation, Push's unbounded walks without a stop
# rule (its temporal head matches near-exactly), and the stop rule alone lifted
align_candidates:
  - {}
  - {normalize: demo}
  - {stop_ratio: null}
  - {lookahead: null, stop_ratio: null}
  - {tie_ratio: 0.5}
  - {normalize: demo, tie_ratio: 0.5}
  - {stop_ratio: null, tie_ratio: 0.5}
  - {lookahead: null, stop_ratio: null, tie_ratio: 0.5}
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
  # co-pseudo-labelled discriminators' reward), as many as RL's
  steps: 20000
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
      # seeds) from 38.0 % (56.0 / 32.7 / 25.3); the continuous one 90.0 / 90.0 % with them
      # (two seeds), 84.7-92.7 % (four) without, and with lr 3e-4 80.7 % (crop 0.8) and
      # 86.0 % (crop 0.95) with them (docs/results.md,
      # docs/measured/discrete-push-study.md). Where the demos allow it, as for discrete
      # actions above
      mirror: true
      # a higher learning rate: the same Oracle with 3e-4 succeeds in 87.3 % after 4500
      # updates (84.0 % after 9000: it plateaus), with 1e-3 in 91.3 % (2000 updates: 55.3 %
      # with 3e-4, 76.7 % with 1e-3)
      lr: 1.0e-3
