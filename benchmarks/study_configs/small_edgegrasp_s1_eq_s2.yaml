# Second test for issue 12's analysis: EdgeGrasp with the interior threshold S1 set to the paper's
# graspable threshold S2 = 0.1, so that the voxelised interior is the whole region the graspable map
# calls graspable (at the start of training Ĝ ≈ 0.5 everywhere, so every point is voxelised; the set
# narrows as Ĝ learns). One value, the paper's own S2, chosen a priori; not tuned. Same budget, seeds,
# dataset and evaluation as the `small` study.
size: small
variants: [edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: [model.graspable.interior_threshold=0.1]
eval:
  edge_only: true
  edge_px: 10
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
