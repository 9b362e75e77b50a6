"""The served dashboard's document patches: fewer websocket frames, no per-patch index.

Every change the server sends a page is one Bokeh ``PATCH-DOC`` message. Two costs of
Bokeh's stock message grew with this dashboard (a py-spy profile of the served process in
the load test, 20 sessions, 4 verifying):

- **One frame pair per array.** Each NumPy column goes as its own binary buffer, two
  websocket frames (a header and the bytes), so a slider move's patch was 79 frames, each
  a write call: 11 % of the server's samples were in websocket writes.
  :class:`PatchSerializer` puts the arrays inline, base64 in the message's JSON
  (``deferred=False``, a form BokehJS decodes as it does buffers): three frames a patch.
- **An index of the whole document per patch.** The stock serializer builds, up front, the
  reference of every model the page already has (``Model.ref`` of each of the document's
  ~960 models: 0.74 ms a patch on a quiet core, 11 % of the samples under load), to look
  up the few a patch mentions. :class:`PatchSerializer` keeps the models and forms a
  reference when it is looked up.

The message is the same otherwise: a test applies both forms of the same patch to copies of
a document and finds the same changed values, dtypes included.

:func:`install` makes ``PATCH-DOC`` messages use this serializer in this process (the
server's set-up, :func:`app.dashboard.prepare_server`).
"""

from __future__ import annotations

import importlib
from typing import Any

from bokeh.core.serialization import Ref, Serializer

# the module (the package's ``patch_doc`` name is the message class)
patch_doc = importlib.import_module("bokeh.protocol.messages.patch_doc")

__all__ = ["PatchSerializer", "install"]


class PatchSerializer(Serializer):
    """Bokeh's serializer with inline arrays and references formed on look-up."""

    def __init__(self, *, references: set = frozenset(), deferred: bool = True,
                 check_circular: bool = False) -> None:
        del deferred  # always inline: a patch is a few frames, not two per array
        super().__init__(deferred=False, check_circular=check_circular)
        self._known = {id(obj): obj for obj in references}

    def has_ref(self, obj: Any) -> bool:
        key = id(obj)
        return key in self._references or key in self._known

    def add_ref(self, obj: Any, ref: Ref) -> None:
        assert not self.has_ref(obj)
        self._references[id(obj)] = ref

    def get_ref(self, obj: Any) -> Ref | None:
        key = id(obj)
        ref = self._references.get(key)
        if ref is None and key in self._known:
            ref = self._references[key] = self._known[key].ref
        return ref


def install() -> bool:
    """Use :class:`PatchSerializer` for the ``PATCH-DOC`` messages of this process.

    Returns False, and changes nothing, where Bokeh's patch module does not build its
    serializer through a module-level ``Serializer`` (another Bokeh).
    """
    if getattr(patch_doc, "Serializer", None) not in (Serializer, PatchSerializer):
        return False
    patch_doc.Serializer = PatchSerializer
    return True
