"""Entry point for ``panel serve app/serve.py`` (one :class:`~app.Dashboard` per session).

``python -m app`` does the same with loopback defaults and a clean shutdown of the solver
workers; use this file when a Panel server setup (``--num-procs``, ``--prefix``, ...) is wanted.
"""

import panel as pn

from app.dashboard import TITLE, Dashboard, prepare_server

prepare_server()
pn.extension(notifications=False)

Dashboard().servable(title=TITLE)
