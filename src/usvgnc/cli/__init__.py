"""Command line interface (``usvgnc``)."""
