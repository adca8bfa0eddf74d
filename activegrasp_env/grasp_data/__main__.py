"""``python -m activegrasp_env.grasp_data generate|info ...`` (the same as ``activegrasp data ...``)."""
from .generate import main

raise SystemExit(main())
