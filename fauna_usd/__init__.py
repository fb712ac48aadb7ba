"""fauna_usd: articulated 3D motion from monocular video with fauna snakes.

Implements Wilhelms, Van Gelder, Atkinson-Derman and Luo, "Human Motion from
Active Contours" inside a USD pipeline. Importing the package loads no USD:
the schema is registered when the stage layer (:mod:`fauna_usd.stage`) is
first imported, so import that before opening stages with ``pxr`` yourself.
"""

__version__ = "0.1.0"
