"""What the JSBSim and MuJoCo loops share: the scenario (references, sensor
fault, sensor clipping), the surface mapping found by probing a model, the
session configuration, the lockstep loop through a skyhold server, the
metrics, the comparison table, the JSON report and the plot.

A plant (see `Plant`) only has to say how to advance its simulator and what
its trimmed state, surface map and control effectiveness are; everything the
controller sees is produced here, on the client side, from the plant's truth.
"""

from .loop import (ENVELOPE_DEG, MAX_TRACKING_ERROR_DEG, Trace, compared_kinds, fly, fly_clean, lost, run,
                   server_address)
from .chatter import CHATTER_REVERSALS_PER_S, chatter, reversals
from .plant import Autothrottle, Plant, Truth, measure_noise, session_config
from .report import fair_table, metrics, plot, table, write_json
from .scenario import (AXES, GRAVITY, KINDS, SURFACES, Reference, Scenario, add_scenario_arguments,
                       parse_sequence, parse_triple, scenario_from_args, smooth_steps, wrap)
from .surfaces import CONVENTION, SurfaceAxis, SurfaceMap, assign_signs, probed_axis

__all__ = [
    "AXES", "Autothrottle", "CHATTER_REVERSALS_PER_S", "CONVENTION", "ENVELOPE_DEG", "GRAVITY", "KINDS", "MAX_TRACKING_ERROR_DEG", "Plant",
    "Reference", "SURFACES", "Scenario", "SurfaceAxis", "SurfaceMap", "Trace", "Truth", "add_scenario_arguments",
    "assign_signs", "fair_table", "chatter", "compared_kinds", "fly", "fly_clean", "lost", "measure_noise", "metrics", "parse_sequence", "parse_triple", "plot", "probed_axis", "reversals", "run",
    "scenario_from_args", "server_address", "session_config", "smooth_steps", "table", "wrap", "write_json",
]
