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
  # TCC plus a self-supervised auxiliary (the gripper's remaining displacement to where its
  # own demo ends, from recorded proprioception; no labels). Pure TCC from random init does
  # not separate extraneous frames within this CPU budget (see README, Status).
  aux: hindsight
  aux_weight: 10.0
align:
  # UVA defaults (eil/align/uva.py) but a bounded look-ahead: 20 frames, as long as the
  # longest extraneous stretch in the Reach and Stir datasets (20 and 19 frames; Push's are
  # up to 24, and Push looks ahead without bound, below) and under a third of a demo. Unbounded,
  # a demo's walk can jump far ahead on a near match and its stop rule then ends it early
  # (Stir: 69.5 % of task frames kept at 3.5 % share; with 20: 90.5 % at 1.3 %). Chosen
  # after looking at those label metrics.
  lookahead: 20
policy:
  backbone: conv
  # the same number of updates for BC, EIL and the Oracle (about 80 epochs of the Oracle's
  # 36 training demos; 40 epochs left the Oracle at 80-85 % on Reach, 80 gave 91 %)
  steps: 4500
  batch_size: 32
eval:
  episodes: 50
  seeds: 3
  videos: 2
tasks:
  reach:
    embed:
      # Reach: gripper state as an input, and the hindsight displacement from where each
      # frame's action leads (hindsight-next), read from the embedding's own first three
      # dimensions with weight 100. The same UVA options then leave 3.7 % extraneous frames
      # and keep 95.0 % of the task frames (a second Reach dataset, seed 5000, that the
      # encoder never saw: 3.6 % / 94.7 %). Before: remaining (linear head) 10.3 % / 90.3 %;
      # hindsight from the frame itself 6.6 % / 98.2 % (the first strides of an excursion
      # stood where the path was).
      inputs: image-action-state
      aux: hindsight-next
      aux_weight: 100.0
      aux_readout: embedding
    align:
      # each demo's embeddings rescaled to their own range before UVA: the displacement still
      # to go is as long as this demo's goal is far, which differs between demos. Extraneous
      # share after / task frames kept: 0.4 % / 92.3 % (without: 3.7 % / 95.0 %; on the
      # seed-5000 Reach dataset 0.4 % / 90.8 % against 3.6 % / 94.7 %). Not for Stir (2.1 % /
      # 92.3 % against 1.3 % / 90.5 %) or Push (3.3 % / 33.1 % against 3.9 % / 41.7 %).
      normalize: demo
  push:
    embed:
      # Push: gripper state as an input and the fraction of its way still to go, read from
      # the embedding itself (held-out tau 0.58). The figures in this section were measured
      # with the camera Push had before (above the table); with push.yaml's low front
      # camera, UVA on the temporal head's outputs gives 4.2 % / 89.0 %. UVA on these frame
      # embeddings leaves 3.9 % extraneous frames and keeps only 41.7 % of the task frames:
      # coming back down from an upward excursion looks like the first approach to the cube
      # in any one frame.
      inputs: image-action-state
      aux: remaining
      aux_readout: embedding
    temporal:
      # A causal GRU (eil/embed/temporal.py) therefore reads each demo's frame embeddings
      # and gripper state in order and is fitted to the contact target (eil/embed/targets.py:
      # the way to the first touch of the table, the share of the travel there still to
      # come, the height; from recorded proprioception, no labels). UVA on its outputs:
      # 4.6 % / 87.6 % (seeds 1, 2: 3.8 % / 89.8 %, 4.3 % / 89.4 %). The gripper state alone
      # does as well (4.5 % / 90.3 %), the frame embeddings alone a little worse (4.1 % /
      # 86.6 %); README, Status.
      target: contact
      inputs: embedding-state
    align:
      # without bound, and no stop rule: the head's outputs match near-exactly, so the
      # median match distance is small and the stop rule (3 x it) ends walks early
      # (5.8 % / 64.0 % with it)
      lookahead: null
      stop_ratio: null
