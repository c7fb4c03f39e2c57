"""Shared test set-up: the helpers folder on sys.path, and a loud failure when shared data is missing.

A test module that needs files from ../shared lists them in ``NEEDS_SHARED``; without them each of its tests
fails with a message naming what is missing (never a silent skip: the MPI oracle and the restart tests must
not vanish from CI because a folder is absent).
"""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from harness import missing_shared  # noqa: E402


@pytest.fixture(autouse=True)
def _shared_data_present(request):
    needs = getattr(request.module, "NEEDS_SHARED", ())
    message = missing_shared(needs)
    if message:
        pytest.fail(message, pytrace=False)
