"""Fixtures shared by every package's tests."""
import itertools
import os

import pytest

_domains = itertools.count(int(os.environ.get('LCBF_TEST_DOMAIN_BASE', '60')) + os.getpid() % 40)


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID of its own for each test, so tests do not see each other."""
    return next(_domains) % 230
