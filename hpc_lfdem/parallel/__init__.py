"""The engine's MPI-aware code: slab decomposition, migration and halo exchange (halo.py) and
global reductions and gathers (reduce.py). Nothing else in the engine touches a communicator."""
