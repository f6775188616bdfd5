"""`python -m server.cli ...`: the htlab command without its console script."""

from . import run

run()
