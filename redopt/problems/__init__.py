"""Published problems as scenarios: MoveIt planning scenes and requests (``moveit``), a certified
joint path per problem planned with OMPL on redopt's exact distances (``certificate``), and the
MotionBenchMaker problem set, fetched and converted on first use (``mbm``). docs/problems.md."""

from __future__ import annotations

from .moveit import PlanningProblem, read_problem, read_request, read_scene

__all__ = ["PlanningProblem", "read_problem", "read_request", "read_scene"]
