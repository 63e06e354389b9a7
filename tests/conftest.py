"""Tests compare with references in float64; a fixture switches to float32 where a
test is parametrised over both."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(params=["float64", "float32"])
def precision(request):
    """Run the test in both precisions; restores float64 afterwards."""
    jax.config.update("jax_enable_x64", request.param == "float64")
    yield request.param
    jax.config.update("jax_enable_x64", True)
