"""One ``--help`` formatter for every jackdem sub-command."""
from __future__ import annotations

import argparse


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Append ``(default: X)`` only where the help text does not state its default itself
    and there is a value to show (``None`` means "see the text", not a value)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default is None:
            return text
        return super()._get_help_string(action)
