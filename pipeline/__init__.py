"""walkcap: a monocular video of a walking person -> an OpenUSD asset, rendered back with Mitsuba.

The package `pipeline` holds orchestration (CLI, config, USD I/O and conventions, video and image
I/O, colour management, validation, errors). Numerical knowledge lives in `schemas`, capture
stages in `stages`, the Mitsuba bridge in `renders`.
"""

__version__ = "0.1.0"
