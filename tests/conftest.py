import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")   # MuJoCo renders headless; set before it is imported

from muscle_fmu.model import protocols, reference


@pytest.fixture(scope="session")
def protos():
    """The load-spring protocols (the imposed-length ones: test_imposed.py, validate)."""
    return protocols.load_spring()


@pytest.fixture(scope="session")
def ref_traces(protos):
    """Converged reference traces of every protocol, computed once per run."""
    return {n: reference.simulate(pr.settings, pr.stop_time, v_ext_steps=pr.v_ext)
            for n, pr in protos.items()}


@pytest.fixture(scope="session")
def fmu_path():
    from muscle_fmu.fmu.build import build
    return build()


@pytest.fixture(scope="session")
def structure_fmu(fmu_path):
    """build/structure.fmu beside the muscle's (one build at a time across workers)."""
    from muscle_fmu import files
    from muscle_fmu.bodies.structure import build_structure
    with files.build_lock(fmu_path.parent):
        return build_structure(fmu_path.parent / "structure.fmu")


@pytest.fixture(scope="session")
def unzipped(fmu_path, tmp_path_factory):
    import fmpy
    return fmpy.extract(str(fmu_path), unzipdir=str(tmp_path_factory.mktemp("fmu")))


@pytest.fixture(scope="module")
def native(fmu_path):
    """The model in-process through the FMU's batch library."""
    from muscle_fmu.fmu.native import NativeModel
    nm = NativeModel(fmu_path)
    yield nm
    nm.close()



@pytest.fixture(scope="session")
def fmu3_path(fmu_path):
    """The FMI 3.0 FMU, built with the 2.0 one."""
    from muscle_fmu.fmu.build import fmi3_beside
    return fmi3_beside(fmu_path)


@pytest.fixture(scope="session")
def unzipped3(fmu3_path, tmp_path_factory):
    import fmpy
    return fmpy.extract(str(fmu3_path), unzipdir=str(tmp_path_factory.mktemp("fmu3")))
