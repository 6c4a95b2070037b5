"""Plan actions as robot and gripper commands, run on any backend."""
