"""Registry of CLI command modules: importing this module imports each of them."""

# Each import registers its commands on gelbots.cli.app.
import gelbots.cli.chains  # noqa: F401
import gelbots.cli.pattern  # noqa: F401
import gelbots.cli.swell_cube  # noqa: F401
import gelbots.cli.swelling  # noqa: F401
import gelbots.cli.walk  # noqa: F401
from gelbots.cli import (
    info,  # noqa: F401
    reference,  # noqa: F401
    run,  # noqa: F401
    sweep,  # noqa: F401
)
