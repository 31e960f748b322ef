"""coid: correspondence identification between connected vehicles' observations."""

__version__ = "0.1.0"


def __getattr__(name):
    # coid.observe: turn a camera frame and any detector's boxes into an Observation
    if name == "observe":
        from coid.sim.observe import observe

        return observe
    raise AttributeError(f"module 'coid' has no attribute {name!r}")
