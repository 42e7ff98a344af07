"""Figures and headless video."""
