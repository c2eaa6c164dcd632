"""cdpr-follow: constant distance and orientation following of an unknown surface with a
cable-driven parallel robot (Rousseau, Pedemonte, Caro, Chaumette, ICRA 2023)."""

from __future__ import annotations

__version__ = "0.1.0"
