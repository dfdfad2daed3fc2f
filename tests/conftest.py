import pytest

from muscle_fmu import protocols, reference


@pytest.fixture(scope="session")
def protos():
    return protocols.load_all()


@pytest.fixture(scope="session")
def ref_traces(protos):
    """Converged reference traces of every protocol, computed once per run."""
    return {n: reference.simulate(pr.settings, pr.stop_time, v_ext_steps=pr.v_ext)
            for n, pr in protos.items()}
