"""The lab schema's rules for names that become zenoh keys."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from interfaces.lab import Zenoh


def test_a_run_of_a_mission_with_a_dot_in_its_name_has_a_valid_zenoh_prefix():
    # mission names may hold dots (``l1_v2.1``); `fleet run` puts the run's name into the prefix
    assert Zenoh(prefix="skyhook/20261217-154223-tri_kr4.0").prefix.endswith("kr4.0")


@pytest.mark.parametrize("prefix", ["skyhook/*", "skyhook/a b", "skyhook/$x", ""])
def test_a_prefix_that_is_no_zenoh_key_is_refused(prefix):
    with pytest.raises(ValidationError):
        Zenoh(prefix=prefix)
