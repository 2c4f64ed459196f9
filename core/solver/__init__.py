"""AGIS-lite: the global astrometric solution of sources and attitude (docs/solver.md)."""

from core.solver.agis import (CRITERION, Frame, Solution, deflation_space, fit_frame, frame_rotation_design, solve_pcg,
                              solve_simple_iteration)
from core.solver.normal_equations import CONDITION_LIMIT, BlockPreconditioner, LinearSystem, SingularSystemError
from core.solver.splines import AttitudeSplines

__all__ = ["AttitudeSplines", "BlockPreconditioner", "CONDITION_LIMIT", "CRITERION", "Frame", "LinearSystem",
           "SingularSystemError", "Solution", "deflation_space", "fit_frame", "frame_rotation_design", "solve_pcg",
           "solve_simple_iteration"]
