"""Checking a pack folder whole: its scenes, device models and rule tests."""
