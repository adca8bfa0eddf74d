"""``python -m experiments.gain_terms``: see gain_terms.py."""
import sys

from .gain_terms import main

sys.exit(main())
