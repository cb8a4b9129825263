"""Shared test fixtures: paths to the shared recordings, a headless matplotlib."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GEARML_SHARED", REPO_ROOT.parent / "shared"))
SPECTRAQUEST_DIR = SHARED / "data" / "spectraquest"
PHM09_DIR = SHARED / "data" / "phm09"


@pytest.fixture(scope="session")
def spectraquest_dir() -> Path:
    """Folder of the SpectraQuest recordings.

    Tests using it are skipped where the recordings are absent, unless ``GEARML_REQUIRE_DATA`` is set
    (CI sets it), so an acceptance test on real data cannot vanish silently there.
    """
    if not any(SPECTRAQUEST_DIR.glob("*30hz*.csv.gz")):
        message = f"SpectraQuest recordings not found in {SPECTRAQUEST_DIR}"
        if os.environ.get("GEARML_REQUIRE_DATA"):
            pytest.fail(message + " (GEARML_REQUIRE_DATA is set)")
        pytest.skip(message)
    return SPECTRAQUEST_DIR


@pytest.fixture(scope="session")
def phm09_dir() -> Path:
    """Folder of the PHM 2009 gearbox subset (zip archives and ``manifest.csv``); skipped where absent
    unless ``GEARML_REQUIRE_DATA`` is set, like :func:`spectraquest_dir`."""
    if not any(PHM09_DIR.glob("*.zip")) or not (PHM09_DIR / "manifest.csv").is_file():
        message = f"PHM 2009 recordings not found in {PHM09_DIR}"
        if os.environ.get("GEARML_REQUIRE_DATA"):
            pytest.fail(message + " (GEARML_REQUIRE_DATA is set)")
        pytest.skip(message)
    return PHM09_DIR
