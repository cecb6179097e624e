"""Two-rank tests: run as `mpirun -n 2 python -m mpi4py -m pytest tests/mpi`.

`python -m mpi4py` aborts every rank when one raises, so a failure never hangs the job.
Only rank 0 prints pytest's report; every rank's exit code still counts.
"""
import pytest
from mpi4py import MPI


def pytest_configure(config):
    if MPI.COMM_WORLD.rank != 0:
        config.option.verbose = -2
        tr = config.pluginmanager.get_plugin("terminalreporter")
        if tr is not None:
            config.pluginmanager.unregister(tr)


@pytest.fixture
def comm():
    return MPI.COMM_WORLD
