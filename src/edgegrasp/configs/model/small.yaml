# CPU-trainable size (the shipped checkpoint): a random-initialised, trainable 4-block ViT on a
# 224x400 image, 64-channel features, the paper's 25,000 points, 1024 seeds and all head constants.
size: small
feature_channels: 64
input:
  num_points: 25000
  image_height: 224          # 14 x 16
  image_width: 400           # 25 x 16 (16:9 like GraspNet frames)
image:
  pretrained: null
  freeze: null               # auto: frozen exactly when pretrained is set (a pretrain checkpoint)
  hidden_size: 192
  num_layers: 4
  num_heads: 3
  mlp_ratio: 4
  patch_size: 14
  intermediate_layers: [2, 3, 4]    # ViT blocks; for kind conv, stages (strides 4, 8, 16)
  kind: vit                  # or conv: the convolutional encoder (models/conv_encoder.py)
  conv_widths: [32, 64, 128, 256]   # kind conv: 2.03 M parameters on 8 channels (the ViT: 2.13 M)
  conv_blocks: [0, 1, 1, 1]       # residual blocks per stage
graspable:
  channels: 32
  num_blocks: 1
external:
  f_channels: [32, 64, 128]
  strides: [4, 8, 16]
cnn:
  channels: [16, 32, 64]
  out_channels: 16
point:
  init_dim: 16
  planes: [16, 32, 64, 64, 64, 64, 64, 64]
  conv0_kernel: 5
  propagation_neighbors: 3
fusion:
  window_size: 3
  window_stride_px: 4.0
  num_heads: 4
  mlp_ratio: 2
heads:
  num_seeds: 1024
  crop_channels: [64, 64]
