"""Shared test code, on sys.path for every test tree (pyproject `pythonpath`).

`testkit.rig` holds the rig as module-level constants for `parametrize` and module
constants; fixtures (rig, model, ros, probe) are in the root conftest.py.  `testkit.bags`
reads a recorded bag by lockstep tick, `testkit.lockstep` compares a graph's bag with the
in-process runner.  Test modules import from here, never from each other.
"""
