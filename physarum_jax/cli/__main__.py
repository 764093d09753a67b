"""``python -m physarum_jax.cli``: the console command (console.main takes Ctrl-C over first)."""
import sys

from .console import main

sys.exit(main())
