# tiny: a smoke test of every stage and artifact (the temporal head included) in about a
# minute (tests use it).
name: tiny
collect:
  episodes: 4
  perfect_episodes: 3
  heldout_episodes: 2
  image_size: 32
  action_space: continuous
  workers: 1
embed:
  backbone: conv
  steps: 4
  batch_videos: 2
  frames: 6
  eval_every: 2
  checkpoint_every: 2
temporal:
  steps: 5
  hidden: 8
# two encoder recipes, chosen between (with the UVA options below) without labels
# (eil/align/choose.py): this one with the temporal head above, and one with an auxiliary
# and none
embed_candidates:
  - {}
  - {embed: {aux: hindsight}, temporal: none}
align: {}
# two sets of UVA options, chosen between by the label-free score (eil/align/choose.py)
align_candidates: [{}, {normalize: demo}]
policy:
  backbone: conv
  epochs: 1
  val_demos: 1
rl:
  steps: 64  # environment steps (method rl)
rilco:
  steps: 64  # environment steps (method rilco)
  rollout: 32
eval:
  episodes: 2
  seeds: 2
  videos: 1
