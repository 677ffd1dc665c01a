import pytest

from dem import params as P


@pytest.fixture
def start_params():
    """Table 4 starting values for all levels (a complete, valid parameter document)."""
    return P.starting_params()
