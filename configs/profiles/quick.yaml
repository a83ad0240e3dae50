# quick: the whole pipeline on this 2-core CPU machine in well under 30 minutes.
# The light conv backbone stands in for ResNet-18 (the paper profile uses ResNet-18).
name: quick
collect:
  episodes: 40          # the authors' 40 training demos
  perfect_episodes: 40  # the Oracle's demos
  heldout_episodes: 16  # perfect demos that validate the encoder
  image_size: 84
  action_space: continuous
  workers: 2
embed:
  backbone: conv
  inputs: image-action
  steps: 1500
align: {}               # UVA defaults (eil/align/uva.py)
policy:
  backbone: conv
  epochs: 30
  batch_size: 32
eval:
  episodes: 50
  seeds: 3
  videos: 2
