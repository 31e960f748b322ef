"""coid: correspondence identification between connected vehicles' observations."""

__version__ = "0.1.0"
