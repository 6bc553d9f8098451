import os
import shutil
import tempfile

import pytest

_OWN_CACHE: str | None = None


def pytest_configure(config):
    """The test run gets its own compile cache (never the user's ~/.cache/vrs-symbolic).

    ``VRS_TEST_CACHE_DIR`` names a folder to keep between runs (faster re-runs); otherwise a
    fresh temporary folder is used and removed at the end. The pytest-xdist workers share the
    controller's folder: a Function two workers need is built once (the cache's writes are atomic).
    """
    global _OWN_CACHE
    keep = os.environ.get("VRS_TEST_CACHE_DIR")
    if hasattr(config, "workerinput") and os.environ.get("VRS_CACHE_DIR"):
        return  # a pytest-xdist worker: the controller's folder (set before it started the workers), shared
    if keep:
        os.makedirs(keep, exist_ok=True)
        os.environ["VRS_CACHE_DIR"] = keep
    else:
        _OWN_CACHE = tempfile.mkdtemp(prefix="vrs-test-cache-")
        os.environ["VRS_CACHE_DIR"] = _OWN_CACHE


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


@pytest.fixture(scope="session")
def paper_gains():
    from vrs_symbolic.params import load_gains

    return load_gains("paper")
