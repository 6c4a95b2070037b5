"""``python -m remp_robot`` = ``remp-robot``."""
from remp_robot.cli.main import main

main()
