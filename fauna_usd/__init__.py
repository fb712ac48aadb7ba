"""fauna_usd: articulated 3D motion from monocular video with fauna snakes.

Implements Wilhelms, Van Gelder, Atkinson-Derman and Luo, "Human Motion from
Active Contours" inside a USD pipeline. Importing the package registers its
USD schemas, so import it before opening any stage.
"""
from .schema import register as _register_schemas

__version__ = "0.1.0"

_register_schemas()
