"""coid: correspondence identification between connected vehicles' observations."""

__version__ = "0.1.0"

from coid import match  # noqa: E402  - coid.match(obs_a, obs_b) is the integrator's call
from coid.api import observation_from_dict  # noqa: E402

__all__ = ["match", "observation_from_dict"]


def __getattr__(name):
    # coid.observe: turn a camera frame and any detector's boxes into an Observation
    if name == "observe":
        from coid.sim.observe import observe

        return observe
    raise AttributeError(f"module 'coid' has no attribute {name!r}")
