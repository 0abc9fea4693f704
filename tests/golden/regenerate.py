"""Regenerate tests/golden/regression.json: ``python tests/golden/regenerate.py``.

Run it only when a behaviour change is intended, and say so in the commit message.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from cases import CASES  # noqa: E402

if __name__ == "__main__":
    out = {name: case() for name, case in CASES.items()}
    (HERE / "regression.json").write_text(json.dumps(out, indent=1) + "\n")
