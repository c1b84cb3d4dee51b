"""``python -m pinbarrier.viz --serve``: the loopback meshcat server process (see :mod:`pinbarrier.viz.server`)."""

from .server import main

main()
