"""The editor page of ``fauna-usd edit``: a local web page over one shot.

- :mod:`.server`: the Starlette app (routes, the JSON API) and the uvicorn server on 127.0.0.1;
- :mod:`.security`: the token, Host and Origin checks every request passes;
- :mod:`.session`: one shot's state (:class:`EditorSession`) and its track job, built from:
  :mod:`.reads` (the shot, overview, frame and plate payloads), :mod:`.edits` (snake edits),
  :mod:`.history` (edits under the shot lock, undo and redo), :mod:`.posing` (pose drafts,
  keying, segment scales) and :mod:`.values` (edit layers, prim folders, request checks);
- :mod:`.pose`: posing on the plate (turn a segment about its joint in the image plane or out
  of it, flip its side, move the root), numpy only;
- :mod:`.proxies`: reduced plate images cached in ``SHOT/.fauna_editor/``;
- :mod:`.tracking`: ``fauna-usd track`` in a background process, with its progress;
- ``static/``: the page (plain JavaScript on a canvas, ``editor.js`` and its drawing ``draw.js``;
  no build step, nothing from the network).

No module here imports pxr: the USD work goes through :mod:`fauna_usd.stage`, imported
inside the functions that need it.
"""
