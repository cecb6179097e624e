"""Figures (matplotlib, Agg backend), drawn from analysis outputs and run files only."""
