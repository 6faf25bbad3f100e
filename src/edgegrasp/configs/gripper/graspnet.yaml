# The parallel-jaw gripper of GraspNet-1Billion's labels and evaluator (reference B.2, D.7, E.3d), metres,
# in the gripper frame (x approach, y closing, z height). Loaded as edgegrasp.grasp.gripper.GRASPNET_GRIPPER;
# another gripper is another file of these six fields (GripperSpec.from_yaml / load_gripper).
max_width: 0.10       # largest opening; also the grasp grid's width bound (edgegrasp.grasp.grid)
finger_width: 0.01    # finger thickness along y
finger_length: 0.06   # finger length along x, used by the model-free collision detector
height: 0.02          # finger extent along z (graspnetAPI's GRASP_HEIGHT)
base_depth: 0.02      # grasp centre back to the palm (graspnetAPI's depth_base)
approach_dist: 0.05   # approach box behind the palm (the collision detector's)
