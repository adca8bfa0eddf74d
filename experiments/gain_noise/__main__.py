"""``python -m experiments.gain_noise``: see gain_noise.py."""
import sys

from .gain_noise import main

sys.exit(main())
