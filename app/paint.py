"""A repaint fix for the served page: Bokeh's per-renderer style sheets rewritten only when
they change.

Each paint of a Bokeh plot calls ``update_position`` on every renderer, which sets the
``textContent`` of that renderer's inline ``<style>`` element, and Chromium treats every such
write as a style-rule change even when the text is the same. The visual properties then read
``getComputedStyle`` (bokeh/bokeh#15286), so each read after such a write forces a style
recalculation: measured on this dashboard, 55 forced recalculations per slider move and
about 20 ms of the page's main thread (a Chromium trace of 10 K_A moves). With the writes
of unchanged text skipped, 9 remain.

A glyph renderer's box (``:host { position: absolute; left; top; width; height }``, the
renderer's empty element over the plot frame) also moved by hundredths of a pixel at every
move, as the axes' label extents changed the frame's layout by that much: one write per
plot and move. The next canvas ``font`` assignment (the first tick label) then waits for a
style recalculation of the page, 1.4-3.3 ms each: 12 ms of the main thread per move (a CPU
profile of 20 K_A moves), and 7 ms more of style-sheet updates in the frame. A box that
moved by less than half a pixel on every side is therefore not rewritten either (then
3 ms and 1.3 ms). The canvas drawing uses the renderer's box itself, not this element, and
the element stays within half a pixel of its box: a change that adds up to half a pixel is
written.

:class:`StyleSheetGuard` is an invisible component whose script wraps
``InlineStyleSheet.prototype._update`` of the page's BokehJS once: a write of the text the
sheet already holds, or of a renderer's box within half a pixel of the one it holds, is
skipped; any other goes through. A BokehJS without that method is left as it is
(``active`` then stays False).

Of the 9 left, 8 came from the axes: every tick-label draw and extent reads the plot's
``base_font_size``, a ``getComputedStyle(el).fontSize`` of the plot's element, after the
previous plot's paint had written its own styles. The same script keeps that value per plot
view, read once and again after a window resize (the only change of the page that can
change it: the layout's media queries); a BokehJS without that getter is left as it is.

What was left of the visual properties' CSS look-ups (bokeh/bokeh#15286) cost 12 ms of
JavaScript per slider move (a CPU profile of 20 K_A moves: one ``getComputedStyle`` per
visual and paint and a ``getPropertyValue`` per property, 7 ms of them for the plots'
background fills). This page defines none of Bokeh's ``--bk-*`` visual variables, so every
look-up returns "" and the model's value is used; the script makes the look-up return ""
at once (``VisualProperties.prototype._get_css_value``, the original kept as
``__original_get_css_value``; tested in Chromium: the original returns "" for every
look-up of a full repaint of every plot). A page that styles plots through such variables
must not use this component.
"""

from __future__ import annotations

import param
from panel.custom import JSComponent

__all__ = ["StyleSheetGuard"]


class StyleSheetGuard(JSComponent):
    """Skip rewrites of Bokeh's inline style sheets with unchanged text (see the module)."""

    active = param.Boolean(default=False, doc="Set by the page once the guard is installed.")

    _esm = r"""
    export function render({ model }) {
      try {
        const dom = window.Bokeh.require("core/dom");
        const sheet = dom.InlineStyleSheet && dom.InlineStyleSheet.prototype;
        if (sheet && typeof sheet._update === "function") {
          if (!sheet.__unchanged_guard) {
            const update = sheet._update;
            // a renderer's box: ":host { position: absolute; left: ..px; top: ..px; ... }"
            const N = "\\s*[-+.\\de]+px;\\s*";
            const BOX = new RegExp("^\\s*:host\\s*\\{\\s*position:\\s*absolute;\\s*left:" + N +
                                   "top:" + N + "width:" + N + "height:" + N + "\\}\\s*$");
            const PX = /([-+.\de]+)px/;
            const nearby = (old, css) => {
              // the same box moved or resized by less than half a pixel on each side
              if (!BOX.test(old) || !BOX.test(css)) {
                return false;
              }
              const a = old.split(PX);
              const b = css.split(PX);
              for (let i = 1; i < a.length; i += 2) {
                if (!(Math.abs(Number(a[i]) - Number(b[i])) < 0.5)) {
                  return false;
                }
              }
              return true;
            };
            sheet._update = function (css) {
              const old = this.el.textContent;
              if (old !== css && !nearby(old, css)) {
                update.call(this, css);
              }
            };
            sheet.__unchanged_guard = true;
          }
          model.active = true;
        }
        const canvas = window.Bokeh.require("models/plots/plot_canvas");
        const view = canvas.PlotView && canvas.PlotView.prototype;
        const getter = view && Object.getOwnPropertyDescriptor(view, "base_font_size");
        if (getter && getter.get && !view.__font_size_cache) {
          let store = new WeakMap();  // plot view -> its font size
          window.addEventListener("resize", () => { store = new WeakMap(); });
          Object.defineProperty(view, "base_font_size", {
            configurable: true,
            get() {
              if (store.has(this)) {
                return store.get(this);
              }
              const size = getter.get.call(this);
              if (size != null && this.el.isConnected) {  // kept once it is styled
                store.set(this, size);
              }
              return size;
            },
          });
          view.__font_size_cache = true;
        }
        const visual = window.Bokeh.require("core/visuals/visual");
        const props = visual.VisualProperties && visual.VisualProperties.prototype;
        if (props && typeof props._get_css_value === "function" && !props.__no_css_visuals) {
          // this page sets no --bk-* visual variables: every look-up would return ""
          props.__original_get_css_value = props._get_css_value;
          props._get_css_value = function (name) { return ""; };
          props.__no_css_visuals = true;
        }
      } catch (err) {
        // another BokehJS: leave it as it is
      }
      const el = document.createElement("span");
      el.style.display = "none";
      return el;
    }
    """
