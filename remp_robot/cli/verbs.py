"""Imports every verb module so that each registers its command on the app."""
from remp_robot.cli import check_cmd  # noqa: F401
from remp_robot.cli import generate_cmd  # noqa: F401
from remp_robot.cli import plan_cmd  # noqa: F401
from remp_robot.cli import bench_cmd  # noqa: F401
from remp_robot.cli import sim_cmd  # noqa: F401
from remp_robot.cli import loop_cmds  # noqa: F401
from remp_robot.cli import perceive_cmd  # noqa: F401
from remp_robot.cli import calibrate_cmd  # noqa: F401
from remp_robot.cli import session_cmds  # noqa: F401
from remp_robot.cli import emulate_cmd  # noqa: F401
from remp_robot.cli import config_cmd  # noqa: F401
from remp_robot.cli import cell_cmd  # noqa: F401
