"""Analysis of run files (read through hpc_lfdem.open_run, never the engine): statistics of
correlated series, per-state-point observables, fits and scaling collapses."""
