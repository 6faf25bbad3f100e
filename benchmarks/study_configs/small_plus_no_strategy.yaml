# the small study plus Table II's first ablation row (edgegrasp_no_strategy); `full` adds gsnet_resnet later
size: small
variants:
- gsnet
- gsnet_rgb
- edgegrasp_no_strategy
- edgegrasp_no_esea
- edgegrasp
seeds:
- 0
- 1
splits:
- test_seen
- test_similar
- test_novel
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: []
eval:
  edge_only: true
  edge_px: 10.0
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
device: null
