# Issue 21's study: every image-using row on the same frozen, pretrained image encoder (edgegrasp
# pretrain, rgb_geometry_plane channels; docs/pretrain.md), beside gsnet (points only: the image settings
# do not reach it). The encoder is the one shipped in the package (edgegrasp:encoder_small_plane, 3,000
# pretraining steps; docs/pretrain.md), so the config runs on any installation; a run of your own goes in
# as model.image.pretrained=PRE/image_encoder.pt.
#   edgegrasp study benchmarks/study_configs/small_pretrained_plane.yaml --dataset DATA --out OUT
# Same budget, seeds, splits and evaluation as the `small` study (docs/study.md), so the from-scratch
# tables stay comparable beside it.
size: small
variants: [gsnet, edgegrasp_no_strategy, edgegrasp_no_esea, edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: [model.input.image_channels=rgb_geometry_plane,
              model.image.pretrained=edgegrasp:encoder_small_plane]
eval:
  edge_only: true
  edge_px: 10
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
