# Franka Hand (Franka Emika / Franka Robotics; the hand of the Panda and of Franka Research 3) with its
# standard fingers, as the box model of edgegrasp.grasp.gripper.GripperSpec: metres, gripper frame
# (x approach, y closing, z height). `--gripper franka_hand`. Where each number comes from:
#   datasheet  = Franka Emika Panda / Franka Research 3 datasheet, "Franka Hand": stroke 80 mm (two
#                fingers, 40 mm each; continuous grasping force 70 N, 140 N peak).
#   URDF       = franka_description (franka_ros): finger joints 0.0584 m and the TCP (centre of the finger
#                pads) 0.1034 m in front of the flange; finger joint limit 0.04 m each.
#   ASSUMPTION = on no datasheet: a rounded estimate of the standard fingers; measure yours and copy this
#                file (`--gripper my_hand.yaml`) where they differ (custom fingers, soft pads).
max_width: 0.080      # datasheet: stroke 80 mm (URDF: 2 x 0.04 m joint limit)
finger_width: 0.012   # ASSUMPTION: finger thickness along the closing axis near the tip, ~1 cm, rounded up
finger_length: 0.054  # URDF: TCP 0.045 m past the finger base; ASSUMPTION: tips ~9 mm past the TCP
height: 0.020         # ASSUMPTION: finger width across the closing plane, ~2 cm
base_depth: 0.020     # ASSUMPTION: graspnetAPI's depth_base (only the evaluator's and labels' boxes use it)
approach_dist: 0.050  # ASSUMPTION: the collision detector's default box behind the palm (hand body + wrist)
# The box model's palm and approach box are as wide as the open fingers; the Franka Hand's body is wider
# (about 0.2 m along y), so a grasp right beside a wall can still touch it with the body.
