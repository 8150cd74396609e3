"""Worlds dirl trains in. Heavy modules (gymnasium, mujoco) are imported lazily."""
