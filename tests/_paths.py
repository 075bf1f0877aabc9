"""Where the test data shared beside the checkout lives: `../shared/data/ycbv` of the repository.

`GOALSCENE_YCBV` overrides it (the folder holding `000001/` and `models/`).
"""

import os
from pathlib import Path

YCBV_DIR = Path(os.environ.get("GOALSCENE_YCBV", Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv"))
YCBV_FRAME = YCBV_DIR / "000001"
YCBV_MODELS = YCBV_DIR / "models"
