# Issue 21's study: every image-using row on the same frozen, pretrained image encoder (edgegrasp
# pretrain, rgb_geometry_plane channels; docs/pretrain.md), beside gsnet (points only: the image settings
# do not reach it). The encoder is the pretrain run of docs/pretrain.md, at the path below (relative to
# the working directory: run from the repo root, or edit it):
#   edgegrasp pretrain train --corpus CORPUS --out runs/pretrain_plane --steps 2000 --channels rgb_geometry_plane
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
              model.image.pretrained=runs/pretrain_plane/image_encoder.pt]
eval:
  edge_only: true
  edge_px: 10
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
