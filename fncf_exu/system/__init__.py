"""The system layer: ``MainSystem`` assembles items into one problem; ``SolveDynamic`` integrates it."""
from fncf_exu.system.main_system import *  # noqa: F401,F403
from fncf_exu.system.main_system import (_change_active_set, _record, _run_compiled, _run_stepwise,  # noqa: F401
                                         _tabulate)
