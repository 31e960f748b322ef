"""The trained network weights of coid (``dmgm``, ``dmgm-nognss``, ``gcn-gm``, ``dgmc``,
``bdgm``), as package data: ``coid.matchers.registry.shipped_weights`` finds them through
``importlib.resources``. No code; the model cards are in ``coid/checkpoints/*.md``."""
