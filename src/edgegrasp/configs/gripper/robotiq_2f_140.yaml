# Robotiq 2F-140 adaptive gripper with its standard fingertips, as the box model of
# edgegrasp.grasp.gripper.GripperSpec: metres, gripper frame (x approach, y closing, z height).
# `--gripper robotiq_2f_140`. Where each number comes from:
#   datasheet  = Robotiq 2F-85 & 2F-140 Instruction Manual, section 6 "Specifications": 2F-140 stroke
#                140 mm (grip force 10-125 N).
#   ASSUMPTION = on no datasheet as a number: a rounded estimate of the standard fingertips; measure yours
#                and copy this file (`--gripper my_gripper.yaml`) where they differ.
# It opens wider than the model's grasp grid (0.10 m, edgegrasp.grasp.grid): no predicted grasp is wider
# than 0.10 m, so none is dropped for its width, and the extra 4 cm are never proposed. The collision
# boxes sit at each grasp's own width (as GSNet's do), not at the fingers opened to 0.14 m on the way in.
max_width: 0.140      # datasheet: stroke 140 mm
finger_width: 0.015   # ASSUMPTION: inner finger + pad thickness along the closing axis, ~1.5 cm
finger_length: 0.075  # ASSUMPTION: fingertip to where the finger linkage meets the palm, ~7.5 cm
height: 0.027         # ASSUMPTION: fingertip pad width across the closing plane, ~2.7 cm
base_depth: 0.020     # ASSUMPTION: graspnetAPI's depth_base (only the evaluator's and labels' boxes use it)
approach_dist: 0.050  # ASSUMPTION: the collision detector's default box behind the palm (body + wrist)
