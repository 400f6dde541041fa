"""protocol/keys.py: every key expression built in one place."""
import pytest

from protocol.keys import Keys

pytestmark = pytest.mark.unit


def test_keys_are_built_in_one_place():
    k = Keys("alpha")
    assert k.prediction(1) == "mc/alpha/uav/1/prediction"
    assert k.camera(2) == "mc/alpha/sim/uav/2/camera/down"
    assert k.alive("agent", 3) == "mc/alpha/alive/agent/3"
    assert Keys.alive_id("mc/alpha/alive/agent/3") == ("agent", "3")
    with pytest.raises(ValueError, match="fleet"):
        Keys("a/b")
