"""Slot schedules (issue 21): a formation changing shape along the path, and the planner that makes them.

* :mod:`vrs_symbolic.schedule.schedule` -- :class:`SlotSchedule` (slots along the VRS arc length,
  C2 splines, the moving slots of the linked loop, TOML I/O);
* :mod:`vrs_symbolic.schedule.planner` -- :func:`plan_passage`, the NLP (casadi.Opti + ipopt).
"""

from vrs_symbolic.schedule.planner import PlannerSettings, PlanResult, plan_passage
from vrs_symbolic.schedule.schedule import ScheduleWindow, SlotSchedule, load_schedule

__all__ = ["PlannerSettings", "PlanResult", "plan_passage", "ScheduleWindow", "SlotSchedule", "load_schedule"]
