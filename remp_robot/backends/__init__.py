"""Robot, gripper and camera backends behind small interfaces (sim: PyBullet; ur: the lab cell)."""
