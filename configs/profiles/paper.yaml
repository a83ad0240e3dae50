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
align: {}
policy:
  backbone: resnet18
  epochs: 100
  batch_size: 64
eval:
  episodes: 50
  seeds: 3
  videos: 4
