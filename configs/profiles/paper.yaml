# paper: the paper's configuration (ResNet-18 encoder and policy), sized for a GPU.
name: paper
collect:
  episodes: 40
  perfect_episodes: 40
  heldout_episodes: 16
  image_size: 84
  action_space: continuous
  workers: 8
embed:
  backbone: resnet18
  inputs: image-action
  steps: 10000
  batch_videos: 8
  # the released code's psi_A: actions as unit vectors (eil's default keeps their length);
  # the paper gives no learning rate: eil's earlier default
  action_norm: unit
  lr: 3.0e-4
# UVA as the paper words it (eil.align.uva.PAPER_UVA): every demo moves every round, no
# gap or stop rule, no look-ahead bound, every demo votes
align:
  wait: false
  gap_ratio: 0.0
  stop_ratio: null
  lookahead: null
  max_voters: null
# BC as the paper's released code trains it: Adam at a constant 3e-4, batches of 10, 200
# epochs
policy:
  backbone: resnet18
  optimizer: adam
  lr: 3.0e-4
  epochs: 200
  batch_size: 10
rl:
  # the paper gives no budget for its RL baseline; ten times quick's
  steps: 200000
rilco:
  steps: 200000  # as RL's
eval:
  episodes: 50
  seeds: 3
  videos: 4
