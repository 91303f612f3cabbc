"""``python -m jackdem.pipeline.cli``: the jackdem command."""
import sys

from .main import main

sys.exit(main())
