# Test size: runs a forward pass in well under a second on a CPU. Every paper constant (views,
# angles, depths, thresholds, cylinder) is kept; only widths, points, seeds and the image shrink.
size: tiny
feature_channels: 16
input:
  num_points: 1024
  image_height: 64           # 4 x 16
  image_width: 112           # 7 x 16
image:
  pretrained: null
  freeze: null               # auto: frozen exactly when pretrained is set (a pretrain checkpoint)
  hidden_size: 32
  num_layers: 2
  num_heads: 2
  mlp_ratio: 2
  patch_size: 14
  intermediate_layers: [1, 2, 2]
  kind: vit                  # or conv (models/conv_encoder.py)
  conv_widths: [8, 16, 32, 40]      # kind conv: 72 k parameters on 8 channels (the ViT: 76 k)
  conv_blocks: [0, 1, 1, 1]       # residual blocks per stage
graspable:
  channels: 16
  num_blocks: 1
external:
  f_channels: [8, 16, 32]
  strides: [4, 8, 16]
cnn:
  channels: [8, 16]
  out_channels: 8
point:
  init_dim: 8
  planes: [8, 8, 16, 16, 16, 16, 16, 16]
  conv0_kernel: 3
  propagation_neighbors: 3
fusion:
  window_size: 3
  window_stride_px: 2.0
  num_heads: 2
  mlp_ratio: 2
heads:
  num_seeds: 64
  crop_channels: [16, 16]
