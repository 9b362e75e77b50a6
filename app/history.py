"""Browser history for the dashboard: Back and Forward restore the view.

Panel's ``pn.state.location`` writes the query string into the address bar (one history
entry per change) but does not listen to the browser's ``popstate`` event: Back changed the
URL and left the view as it was. :class:`BrowserHistory` is a tiny invisible component that
does both directions itself: ``push`` (Python -> browser) adds a history entry for a new
query string, and ``popped`` (browser -> Python) reports the query string the browser
navigated to with Back or Forward, which the dashboard applies without pushing it again (so
that Forward still has somewhere to go).
"""

from __future__ import annotations

import param
from panel.custom import JSComponent

__all__ = ["BrowserHistory"]


class BrowserHistory(JSComponent):
    """Push query strings onto the browser history and report Back/Forward navigation."""

    push = param.String(default="", doc="Query string (with '?') to show; a new history "
                                        "entry when it differs from the address bar's.")
    popped = param.String(default="", doc="Query string the browser went Back/Forward to.")
    pops = param.Integer(default=0, doc="Count of Back/Forward navigations (an event).")

    _esm = """
    export function render({ model }) {
      const show = () => {
        const s = model.push;
        if (s && s !== window.location.search) {
          window.history.pushState({}, "", window.location.pathname + s + window.location.hash);
        }
      };
      model.on("push", show);
      const popped = () => {
        model.popped = window.location.search;
        model.pops = model.pops + 1;
      };
      window.addEventListener("popstate", popped);
      model.on("remove", () => window.removeEventListener("popstate", popped));
      show();
      const el = document.createElement("span");
      el.style.display = "none";
      return el;
    }
    """
