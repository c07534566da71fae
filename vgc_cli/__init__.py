"""The ``vgc`` command: the composition root above vgc_core (and, later, the server).

Each sub-command lives in the module named for it and registers itself in
``main.build_parser``. ``vgc run`` and ``vgc sensitivity`` need only the core.
"""
