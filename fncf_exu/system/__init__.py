"""The system layer: ``MainSystem`` assembles items into one problem; ``SolveDynamic`` integrates it."""
from fncf_exu.system.main_system import *  # noqa: F401,F403
from fncf_exu.system.eigen import ComputeODE2Eigenvalues, SolveStaticLinear  # noqa: F401,E402
from fncf_exu.system.stepper import DynamicSolver  # noqa: F401,E402
