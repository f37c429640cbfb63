"""Reference policies that know the map (for tests, baselines and sanity checks of the task design)."""

from .scripted import SCRIPTED_POLICIES, ScriptedPolicy, sequences

__all__ = ["SCRIPTED_POLICIES", "ScriptedPolicy", "sequences"]
