# a study profile of issues 17 and 18: pure-state-step-lr1.0e-3-tie-jumps.yaml (pure TCC
# psi_I,A,S, each set of UVA options offered with and without keep_short_jumps, chosen
# without labels) with TCC's batches as the paper's profile has them in number of videos (8,
# not 4) and 32 frames a video, not 20: held-out tau on Push 0.46 -> 0.51 (seed 0) and
# 0.57 (seed 1), for 11.5 minutes of training on this CPU instead of 4. The file the
# docs/measured/pure-tcc-b8f32-* runs were made with (the pure-tcc-b8f32-no-jumps-* ones
# with its first eight align_candidates only: the batches alone)
# The light conv backbone stands in for ResNet-18 (the paper profile uses ResNet-18).
name: pure-state-tie-b8f32
collect:
  episodes: 40          # the authors' 40 training demos
  perfect_episodes: 40  # the Oracle's demos
  heldout_episodes: 16  # perfect demos that validate the encoder
  image_size: 84
  action_space: continuous
  workers: 2
embed:
  backbone: conv
  inputs: image-action-state
  steps: 1500
  aux: none
  action_norm: step
  lr: 0.001
  batch_videos: 8
  frames: 32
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
  - {keep_short_jumps: true}
  - {normalize: demo, keep_short_jumps: true}
  - {stop_ratio: null, keep_short_jumps: true}
  - {lookahead: null, stop_ratio: null, keep_short_jumps: true}
  - {tie_ratio: 0.5, keep_short_jumps: true}
  - {normalize: demo, tie_ratio: 0.5, keep_short_jumps: true}
  - {stop_ratio: null, tie_ratio: 0.5, keep_short_jumps: true}
  - {lookahead: null, stop_ratio: null, tie_ratio: 0.5, keep_short_jumps: true}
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
