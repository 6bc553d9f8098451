import os

import pytest

# compiled Functions are cached per test session in a private folder unless the user set one
os.environ.setdefault("VRS_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "vrs-symbolic"))


@pytest.fixture(scope="session")
def paper_gains():
    from vrs_symbolic.params import load_gains

    return load_gains("paper")
