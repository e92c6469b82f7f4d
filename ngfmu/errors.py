"""The one exception class for a user's mistake, shared by every layer of ngfmu.

A :class:`UserError` says, in the user's own terms, what was wrong (the option or key,
its value, the valid range, in the units they typed). The command line prints its message
as one line and exits with code 2; nothing else turns into a traceback. A leaf module: it
imports nothing from ngfmu, and every subpackage may import it.
"""

from __future__ import annotations

USAGE_ERROR_EXIT_CODE = 2
"""Exit code of the command line for a user's mistake (as argparse uses)."""


class UserError(Exception):
    """A mistake in what the user asked for: the message is shown as one line, exit 2."""
