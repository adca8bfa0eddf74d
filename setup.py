"""setup.cfg holds the metadata and dependencies; this adds the package list, which setup.cfg cannot express:
the Python packages plus the data package ``activegrasp_assets``, whose files live in ``assets/``."""
from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["activegrasp_env", "activegrasp_env.*", "policies", "policies.*",
                                    "benchmarks", "benchmarks.*"]) + ["activegrasp_assets"],
    package_dir={"activegrasp_assets": "assets"},
)
