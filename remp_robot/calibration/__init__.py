"""Calibration of the cell: the wrist camera on the flange (hand-eye) and the table in the
robot's base frame, with a ChArUco board.

- :mod:`board`: the board, its image, its pose in a frame;
- :mod:`poses`: robot poses looking at the board from varied angles;
- :mod:`hand_eye`: collection (saved for offline re-solves) and the AX = XB solve;
- :mod:`table`: the workspace frame from three taught points or from the board;
- :mod:`sim_board`, :mod:`sim_run`: the board on the sim's table and a sim collection.

Results are config fragments (``calibration/*.yaml``); see calibration/README.md.
"""
