"""Interactive Panel dashboard of the pulmonary model (a client of ``model`` and ``model.uq``).

>>> from app import Dashboard          # doctest: +SKIP
>>> Dashboard()                         # in Jupyter, after ``pn.extension()``  # doctest: +SKIP

Serve it with ``python -m app [--port P] [--no-show]`` or ``panel serve app/serve.py``.

The names below are imported on first use (PEP 562), so that ``python -m app`` can set up the
process (thread limits of the numerical libraries) before numpy and Panel load, and the
solver worker processes, which import :mod:`app.verify`, do not load Panel at all.
"""

__all__ = ["Dashboard", "available_models", "get_surrogate"]


def __getattr__(name: str):
    if name in __all__:
        from . import dashboard

        return getattr(dashboard, name)
    raise AttributeError(f"module 'app' has no attribute {name!r}")
