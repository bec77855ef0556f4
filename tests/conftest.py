import numpy as np
import pytest

from engine.model.compiled import load_model, model_index


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def index(model):
    return model_index(model)


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)
