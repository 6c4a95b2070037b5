"""Plain values of the REMP problem and their interchange formats."""
