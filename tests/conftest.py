from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DIAGRAMS = REPO / "diagrams"


@pytest.fixture
def diagrams_dir():
    return DIAGRAMS
