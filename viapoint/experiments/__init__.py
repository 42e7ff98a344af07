"""Experiments: run configurations, run folders and their summaries."""
