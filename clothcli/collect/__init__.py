"""Autonomous collection: the gripping iteration (procedure), the session loop, grip policies, sim datasets.

Names are imported on first use (PEP 562), so that `import clothcli.collect.options` (the CLI's help
texts) does not load OpenCV, h5py and the rig.
"""

from importlib import import_module

_WHERE = {
    "GripPolicy": "policies", "RandomPolicy": "policies", "StrongestPolicy": "policies", "policy_by_name": "policies",
    "IterationContext": "procedure", "PerceptionSettings": "procedure", "run_iteration": "procedure",
    "SessionPlan": "session", "SessionResult": "session", "StopRequest": "session", "collect": "session",
    "new_plan": "session", "resume_plan": "session",
}
__all__ = list(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"clothcli.collect.{_WHERE[name]}"), name)
