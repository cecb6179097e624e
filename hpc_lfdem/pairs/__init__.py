"""Pair terms, one module each: lubrication (rate-proportional, in the resistance matrix),
contact (springs in the right-hand side, dashpot in the matrix) and repulsion (right-hand side).
Each is a set of numba functions of one pair; loops over pairs live in hpc_lfdem.assembly."""
