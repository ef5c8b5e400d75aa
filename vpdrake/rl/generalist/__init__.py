"""One learned view planner for parts it has never seen: a part-relative action set, a voxel observation
that never reads the visibility matrix, a 3D-CNN MaskablePPO policy, its training, planning and evaluation."""
