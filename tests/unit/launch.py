"""Shared helper of the tests that start the CLI in child processes, on one rank or under
mpirun."""
from __future__ import annotations

import os


def child_env() -> dict[str, str]:
    """This process's environment without the variables of an MPI launcher (so a child starts
    as its own job), with oversubscription allowed and, as root, Open MPI's run-as-root
    consent."""
    e = {k: v for k, v in os.environ.items()
         if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    e["OMPI_MCA_rmaps_base_oversubscribe"] = "1"
    if os.getuid() == 0:
        e["OMPI_ALLOW_RUN_AS_ROOT"] = e["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    return e
