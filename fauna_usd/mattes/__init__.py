"""Mattes: per-frame subject masks, where a studio has them (issue 14 item 3).

A matte is a single-channel image the size of the plate, 1 on the subject
and 0 on the background (a soft edge in between is allowed), indexed
``[row, col]`` = ``[y, x]``. Three sources, all optional (nothing in
fauna_usd requires a matte):

* a studio's roto or keyer output sequence (``ingest --mattes PATTERN``,
  ``matte SHOT --from PATTERN``; :mod:`fauna_usd.mattes.files`);
* a blue- or green-screen keyer (``matte SHOT --key blue``;
  :mod:`fauna_usd.mattes.key`);
* a background model of a locked-off camera from the shot's own frames
  (``matte SHOT --background``; :mod:`fauna_usd.mattes.background`).

A shot keeps its mattes as 8-bit PNG files under ``SHOT/mattes/``, recorded
on the plate prim as the time-sampled asset attribute ``fauna:matte``
(:mod:`fauna_usd.stage.mattes_io`). The tracker's preparation adds the
matte's boundary to the snakes' edge energy (:func:`fauna_usd.prep.add_matte_edges`).
Pure numpy + OpenCV + OpenImageIO, no USD.
"""

from .background import METHODS, background_mattes
from .files import find_mattes, read_matte, write_matte
from .key import SCREENS, key_threshold, screen_key

__all__ = [
    "METHODS",
    "SCREENS",
    "background_mattes",
    "find_mattes",
    "key_threshold",
    "read_matte",
    "screen_key",
    "write_matte",
]
