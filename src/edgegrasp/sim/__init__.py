"""edgegrasp.sim: grasps executed in pybullet (``edgegrasp simgrasp``; paper Tables IV and V in simulation).

- ``gripper``: a free-floating parallel-jaw gripper built from a ``GripperSpec`` and one grasp's execution
  (pre-grasp → approach → close → lift → hold → shake → success test).
- ``world``: a dataset scene's objects in pybullet, their render through ``synth``'s renderer and noise.
- ``predictors``: the ground-truth oracle, random grasps and the network behind one interface.
- ``episode``: clutter removal and ordered grasping of one scene.
- ``runner``: every scene of a split, resumable, with a progress bar.
- ``report``: ``report.md``, JSON and the contact sheet.
"""
