"""Simulated robots ("plants"): the truth the controller never sees.

Every plant holds the *true* robot geometry and state and moves when given cable velocities;
see :class:`~cdprfollow.plants.base.Plant`. The dynamic plant
:class:`cdprfollow.plants.mujoco.MujocoPlant` needs the optional ``mujoco`` package and is
imported from its module (not here), so the package works without it.
"""

from cdprfollow.plants.base import Plant
from cdprfollow.plants.elastic import ElasticPlant
from cdprfollow.plants.kinematic import KinematicPlant

__all__ = ["ElasticPlant", "KinematicPlant", "Plant"]
