import sys
from pathlib import Path

# The helper actors in tests/helper_actors.py are importable as MODULE:NAME.
sys.path.insert(0, str(Path(__file__).parent))
