"""The synthetic London year: demand, fleet and the historical-dispatcher simulation (``bluelight generate``)."""

from core.simulation.synth.config import SynthConfig, read_synth_config
from core.simulation.synth.generate import (
    SyntheticWorld,
    generate_dataset,
    generate_world,
    generated_span,
    regenerate,
    truth_of,
)

__all__ = [
    "SynthConfig",
    "SyntheticWorld",
    "generate_dataset",
    "generate_world",
    "generated_span",
    "read_synth_config",
    "regenerate",
    "truth_of",
]
