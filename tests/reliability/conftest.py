import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fakes"))

from fake_env import SITE, fake_plugins, fake_site  # noqa: F401
