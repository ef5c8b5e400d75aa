"""Shared fixtures: a per-session cache folder so tests never read a user's cache."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    os.environ["VPDRAKE_CACHE"] = str(tmp_path_factory.mktemp("vpdrake_cache"))
    yield
