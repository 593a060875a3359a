"""Bridges from robots and their middleware to the twin hub."""
