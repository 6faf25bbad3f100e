"""edgegrasp.data: RGB-D frames and the GraspNet-1Billion format.

- ``frame``: ``RGBDFrame`` (rgb, metric depth, intrinsics, mask, label).
- ``graspnet``: ``GraspNetDataset`` (lazy reader), ``read_frame`` (a user's camera frame), ``dump_path``.
- ``graspnet_writer``: ``GraspNetWriter`` (atomic writer of the same layout).
- file formats: ``layout`` (paths), ``images`` (PNG), ``meta`` (.mat), ``annotations`` (XML),
  ``grasp_labels`` (label / collision npz, label grasps), ``sdf_file`` (SDFGen), ``splits``.
"""
