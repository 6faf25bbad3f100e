# Issue 21's study on the convolutional pretrained encoder (edgegrasp:encoder_small_plane_conv, 4,000
# pretraining steps, docs/pretrain.md "The conv run continued"): every image-using row on the same frozen
# encoder, beside gsnet (points only: the image settings do not reach it). Otherwise the budget, seeds,
# splits and evaluation of small_pretrained_plane.yaml (the ViT encoder's study), so the two compare.
#   edgegrasp study benchmarks/study_configs/small_pretrained_plane_conv.yaml --dataset DATA --out OUT
size: small
variants: [gsnet, edgegrasp_no_strategy, edgegrasp_no_esea, edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: [model.input.image_channels=rgb_geometry_plane, model.image.kind=conv,
              model.image.pretrained=edgegrasp:encoder_small_plane_conv]
eval:
  edge_only: true
  edge_px: 10
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
