"""Autonomous collection: the gripping iteration (procedure), the session loop, grip policies, sim datasets."""

from clothcli.collect.policies import GripPolicy, RandomPolicy, StrongestPolicy, policy_by_name
from clothcli.collect.procedure import IterationContext, PerceptionSettings, run_iteration
from clothcli.collect.session import SessionPlan, SessionResult, StopRequest, collect, new_plan, resume_plan

__all__ = [
    "GripPolicy", "RandomPolicy", "StrongestPolicy", "policy_by_name", "IterationContext", "PerceptionSettings",
    "run_iteration", "SessionPlan", "SessionResult", "StopRequest", "collect", "new_plan", "resume_plan",
]
