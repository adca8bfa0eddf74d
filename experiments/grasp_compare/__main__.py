"""``python -m experiments.grasp_compare``: see grasp_compare.py."""
import sys

from .grasp_compare import main

sys.exit(main())
