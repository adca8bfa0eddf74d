"""``python -m experiments.label_quality``: see label_quality.py."""
import sys

from .label_quality import main

sys.exit(main())
