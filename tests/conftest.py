import signal
from pathlib import Path

import pytest

# A shell's background job (`cmd &` without job control, e.g. under nohup) starts with SIGINT
# ignored, and an ignored signal stays ignored across exec: the drake-pfl processes that the
# tests interrupt as Ctrl-C would ignore it. Give this process Python's own handler, so that the
# processes it starts begin with SIGINT at its default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parent.parent
DIAGRAMS = REPO / "diagrams"


@pytest.fixture
def diagrams_dir():
    return DIAGRAMS
