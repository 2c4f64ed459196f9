"""AGIS-lite: the global astrometric solution of sources and attitude (agis.md)."""

from core.solver.agis import Solution, fit_frame, frame_rotation_design, solve_pcg, solve_simple_iteration
from core.solver.normal_equations import BlockPreconditioner, LinearSystem
from core.solver.splines import AttitudeSplines

__all__ = ["AttitudeSplines", "BlockPreconditioner", "LinearSystem", "Solution", "fit_frame",
           "frame_rotation_design", "solve_pcg", "solve_simple_iteration"]
