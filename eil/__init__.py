"""eil: Extraneousness-Aware Imitation Learning (EIL) on a sim/real Franka Panda abstraction."""

__version__ = "0.1.0"


class EilError(Exception):
    """An error the user can act on; the CLI prints its message on one line, no traceback."""
