"""The robot layer (the leaf): the Robot protocol, the MuJoCo simulation, gaits.

It knows nothing of graphs or filters.
"""

from robots.protocol import DetectedObject, Observation, Robot

__all__ = ["DetectedObject", "Observation", "Robot"]
