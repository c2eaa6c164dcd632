"""Simulated robots ("plants"): the truth the controller never sees.

Every plant holds the *true* robot geometry and state and moves when given cable velocities;
see :class:`~cdprfollow.sim.plants.base.Plant`. The dynamic plant
:class:`cdprfollow.sim.plants.mujoco.MujocoPlant` needs the optional ``mujoco`` package and is
imported from its module (not here), so the package works without it.
"""

from cdprfollow.sim.plants.base import Plant
from cdprfollow.sim.plants.elastic import ElasticPlant
from cdprfollow.sim.plants.kinematic import KinematicPlant

__all__ = ["ElasticPlant", "KinematicPlant", "Plant"]
