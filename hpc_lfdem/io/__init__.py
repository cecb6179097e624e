"""HDF5 run files (layout in docs/format.md): written by rank 0 from gathered data."""
