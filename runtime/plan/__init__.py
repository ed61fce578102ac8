"""Motion planning on the flexible model: the rest-to-rest problem, its RK4 (multiple shooting) and
Radau IIA transcriptions, constraints, warm starts, the rigid baseline and the replay.

A layer below ``scenario``: it imports only ``model``, ``backends`` and ``sim`` (and the derivation's
``codegen.chain`` for a model's name).  It never validates a scenario: ``scenario.optimize`` parses the
``[optimize]`` table and hands the checked values down (``problem.PlanSpec`` says which it reads).

Modules: ``problem`` (the spec, the ``Plan``, the transcription's size), ``analysis`` (static
equilibria, the state matrix, the fastest linearised rate), ``shooting`` (RK4), ``radau`` (Radau
IIA), ``constraints``, ``warmstart``, ``baseline`` (the rigid quintic), ``solve`` (``plan_motion``)
and ``replay`` (the torque table through the plant, residual metrics).
"""

from .baseline import quintic_min_duration
from .problem import Plan, PlanSpec
from .replay import residual_metrics
from .solve import plan_motion

__all__ = ["Plan", "PlanSpec", "plan_motion", "quintic_min_duration", "residual_metrics"]
