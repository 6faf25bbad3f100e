# Robotiq 2F-85 adaptive gripper with its standard fingertips, as the box model of
# edgegrasp.grasp.gripper.GripperSpec: metres, gripper frame (x approach, y closing, z height).
# `--gripper robotiq_2f_85`. Where each number comes from:
#   datasheet  = Robotiq 2F-85 & 2F-140 Instruction Manual, section 6 "Specifications": 2F-85 stroke 85 mm
#                (grip force 20-235 N).
#   ASSUMPTION = on no datasheet as a number: a rounded estimate of the standard fingertips; measure yours
#                and copy this file (`--gripper my_gripper.yaml`) where they differ.
max_width: 0.085      # datasheet: stroke 85 mm
finger_width: 0.015   # ASSUMPTION: inner finger + pad thickness along the closing axis, ~1.5 cm
finger_length: 0.060  # ASSUMPTION: fingertip to where the finger linkage meets the palm, ~6 cm
height: 0.022         # ASSUMPTION: fingertip pad width across the closing plane, ~2.2 cm
base_depth: 0.020     # ASSUMPTION: graspnetAPI's depth_base (only the evaluator's and labels' boxes use it)
approach_dist: 0.050  # ASSUMPTION: the collision detector's default box behind the palm (body + wrist)
# The fingers close along an arc (the tips move ~1 cm towards the object while closing, in the manual's
# drawings); the box model is their open, straight pose.
