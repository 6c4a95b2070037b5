"""Calibration of the cell: the wrist camera on the flange (hand-eye) and the table in the
robot's base frame, with a ChArUco board.

- :mod:`board`: the board, its image, its pose in a frame;
- :mod:`poses`: robot poses looking at the board from varied angles;
- :mod:`hand_eye`: the data folder (for offline re-solves) and the AX = XB solve;
- :mod:`table`: the workspace frame from three taught points or from the board;
- :mod:`collect`: views collected on a cell (lab or sim), the solves and their results;
- :mod:`sim_board`: the board on the sim's table.

Results are config fragments (``calibration/*.yaml``); see calibration/README.md.
"""
