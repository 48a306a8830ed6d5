"""Registry of CLI command modules: importing this module imports each of them.

A command module imports only the command line's own modules at its top (typer, the standard
library, numpy); JAX, the engine and the scenarios are imported inside the command bodies, so
that registering every command (and ``--help``) stays fast."""

# Each import registers its commands on gelbots.cli.app; `gelbots --help` lists them in this
# order: the main job, scenario files, the report's figures, helpers.
# isort: off
import gelbots.cli.walk  # noqa: F401
import gelbots.cli.run  # noqa: F401
import gelbots.cli.sweep  # noqa: F401
import gelbots.cli.design  # noqa: F401
import gelbots.cli.examples  # noqa: F401
import gelbots.cli.swell_cube  # noqa: F401
import gelbots.cli.pattern  # noqa: F401
import gelbots.cli.chains  # noqa: F401
import gelbots.cli.swelling  # noqa: F401
import gelbots.cli.reference  # noqa: F401
import gelbots.cli.info  # noqa: F401
# isort: on
