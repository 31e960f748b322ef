"""coid: correspondence identification between connected vehicles' observations."""

__version__ = "0.1.0"

__all__ = ["match", "observation_from_dict", "observe"]


def __getattr__(name):
    # imported on first use, so that `import coid.sim.synthetic` stays numpy-only
    if name == "match":  # coid.match(obs_a, obs_b): the matchers' package, callable
        import importlib

        return importlib.import_module("coid.match")
    if name == "observation_from_dict":
        from coid.api import observation_from_dict

        return observation_from_dict
    # coid.observe: turn a camera frame and any detector's boxes into an Observation
    if name == "observe":
        from coid.sim.observe import observe

        return observe
    raise AttributeError(f"module 'coid' has no attribute {name!r}")
