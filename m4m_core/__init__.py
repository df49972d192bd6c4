"""m4m_core: the M4M planner library (no ROS imports).

Implements Saxena & Likhachev, "Planning for Complex Non-prehensile Manipulation Among Movable
Objects by Interleaving Multi-Agent Pathfinding and Physics-Based Simulation" (M4M), for a PR2
retrieving an object of interest from a cluttered shelf.
"""

__version__ = '0.1.0'
