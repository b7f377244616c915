"""What every service shares, below them all: the scenario format and the shipped scenarios,
rotations and rigid transforms (SO(3), SE(3), SE(2)), and the shape of a solver's answer.

Pure: numpy only, no Zenoh, no clocks. See README.md.
"""
