"""redopt-dls: a damped-least-squares resolver, found by redopt through its entry point."""

from .dls import DLS

__all__ = ["DLS"]
