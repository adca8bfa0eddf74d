"""``python -m experiments.training_curve``: see training_curve.py."""
import sys

from .training_curve import main

sys.exit(main())
