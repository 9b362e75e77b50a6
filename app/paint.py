"""A repaint fix for the served page: Bokeh's per-renderer style sheets rewritten only when
they change.

Each paint of a Bokeh plot calls ``update_position`` on every renderer, which sets the
``textContent`` of that renderer's inline ``<style>`` element, and Chromium treats every such
write as a style-rule change even when the text is the same. The visual properties then read
``getComputedStyle`` (bokeh/bokeh#15286), so each read after such a write forces a style
recalculation: measured on this dashboard, 55 forced recalculations per slider move and
about 20 ms of the page's main thread (a Chromium trace of 10 K_A moves). With the writes
of unchanged text skipped, 9 remain.

:class:`StyleSheetGuard` is an invisible component whose script wraps
``InlineStyleSheet.prototype._update`` of the page's BokehJS once: a write of the text the
sheet already holds is skipped, any other goes through. A BokehJS without that method is
left as it is (``active`` then stays False).
"""

from __future__ import annotations

import param
from panel.custom import JSComponent

__all__ = ["StyleSheetGuard"]


class StyleSheetGuard(JSComponent):
    """Skip rewrites of Bokeh's inline style sheets with unchanged text (see the module)."""

    active = param.Boolean(default=False, doc="Set by the page once the guard is installed.")

    _esm = """
    export function render({ model }) {
      try {
        const dom = window.Bokeh.require("core/dom");
        const sheet = dom.InlineStyleSheet && dom.InlineStyleSheet.prototype;
        if (sheet && typeof sheet._update === "function") {
          if (!sheet.__unchanged_guard) {
            const update = sheet._update;
            sheet._update = function (css) {
              if (this.el.textContent !== css) {
                update.call(this, css);
              }
            };
            sheet.__unchanged_guard = true;
          }
          model.active = true;
        }
      } catch (err) {
        // another BokehJS: leave it as it is
      }
      const el = document.createElement("span");
      el.style.display = "none";
      return el;
    }
    """
