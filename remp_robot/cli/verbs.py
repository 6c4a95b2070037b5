"""Imports every verb module so that each registers its command on the app."""
from remp_robot.cli import check_cmd  # noqa: F401
