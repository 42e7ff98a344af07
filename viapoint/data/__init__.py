"""Pen trajectories: Hershey letters and words, recordings, the LASA handwriting set."""
