"""The web GUI (``usvgnc serve``, SPEC 3.6): draw paths, simulate, supervise a live run.

- :mod:`usvgnc.web.server`: :func:`create_app`, the FastAPI application and its routes.
- :mod:`usvgnc.web.security`: session token, request size limit, security headers.
- :mod:`usvgnc.web.live`: the relay between one ``usvgnc run`` and the pages.
- :mod:`usvgnc.web.path_tables`: ``[path]`` tables: validation, preview, import, export.
- :mod:`usvgnc.web.runs`: the simulated runs kept for downloads.
- ``static/``: the page (``index.html``, its script and style), served as it is.

FastAPI is imported by :mod:`usvgnc.web.server` only, so ``import usvgnc.web`` is cheap.
"""

__all__ = ["create_app"]


def __getattr__(name: str):
    if name == "create_app":
        from usvgnc.web.server import create_app

        return create_app
    raise AttributeError(f"module 'usvgnc.web' has no attribute {name!r}")
