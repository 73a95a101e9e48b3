"""STUB - replaced by the map-files helper."""
from .grid import GridMap


def load_map(path) -> GridMap:
    raise NotImplementedError
