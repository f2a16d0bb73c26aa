"""The test helpers (tests/_fixtures_*.py), registered once as pytest plugins.

Listing them in ``pytest_plugins`` loads each helper module once, at start-up, under its one
name (pytest rewrites the asserts in it too). Tests import what they use from those same
names (``from _fixtures_data import small_episode``; tests/ is on ``sys.path`` in pytest's
default import mode), never as ``tests._fixtures_*``, which would load a second copy.
bench/*.py put tests/ on ``sys.path`` and import them by the same names.

Not listed: tests/_fixtures_live.py, whose module-scoped autouse fixture (a DDS domain id
per test module) must apply only to the live test modules that import it; as a plugin it
would run around every test module.
"""

pytest_plugins = [
    "_fixtures_analysis",
    "_fixtures_classifier",
    "_fixtures_data",
    "_fixtures_import",
    "_fixtures_make",
    "_fixtures_mapping",
    "_fixtures_simulate",
    "_fixtures_teleop",
]
