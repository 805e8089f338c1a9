"""Rollouts simulated for a consumer on the device (``Simulation``), never written.

``tune``, ``evaluate`` and ``sweep --simulate`` read a ``Simulation`` as a dataset
(``jaxslip.tune.pipeline``): each chunk's records stay where they were simulated.
"""

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from jaxslip import data, sharding
from jaxslip.model import physics as phys
from jaxslip.simjob import PER_ROLLOUT_KEYS, SimJob, header, simulate_chunks


class Simulation(NamedTuple):
    """Rollouts simulated for a consumer on the device, which reads them as a dataset.

    ``tune``, ``evaluate`` and ``sweep --simulate`` (``jaxslip.tune.pipeline``): each
    chunk's records stay where they were simulated and are reduced there (``reduce``);
    only what the reduction brings to the host (counts, factors) comes back.

    Attributes:
      job: the simulation (no sim-to-real factors: those apply on the host,
        ``on_device`` says whether a job can).
      on_progress: ``on_progress(rollout_steps_done, total)``.
      devices: the simulation's devices (``sharding.rollout_mesh``).
    """

    job: SimJob
    on_progress: Callable[[int, int], None] | None = None
    devices: sharding.Devices = None

    def __str__(self) -> str:
        j = self.job
        return f"<{j.robot.name} {j.scenario} simulated on the device: seed {j.seed}, " \
               f"{j.rollouts} rollouts>"  # fmt: skip

    @property
    def manifest(self) -> dict:
        """The manifest fields that identify the rollouts (``header``; no counts)."""
        return {"format_version": data.FORMAT_VERSION, **header(self.job)}

    def keys(self) -> set[str]:
        """The series each chunk gives (recorded and derived) and the per-rollout keys."""
        stored = set(self.job.fields) | {"t", *PER_ROLLOUT_KEYS}
        return stored | data.derivable(stored)

    def reduce(self, reduce: Callable[[dict, dict], Any]) -> tuple[dict, list]:
        """Simulates chunk by chunk; ``reduce(arrays, manifest)`` of each on the device.

        ``arrays`` holds the chunk's records as JAX arrays (``t``, ``valid``,
        ``rollout_index`` and ``gait`` on the host), as a dataset's chunk would (derived
        series not added: the reduction asks ``data.DERIVED`` for them).

        Returns:
          (the manifest, with its counts; the reductions, in chunk order).
        """
        job = self.job
        if job.deterministic:
            phys.set_deterministic(job.physics)
        mesh = sharding.rollout_mesh(phys.rollout_devices(job.physics, self.devices))
        head = {**header(job, mesh), "format_version": data.FORMAT_VERSION, "complete": True,
                "chunks": [], "in_memory": True, "keys": sorted(self.keys())}  # fmt: skip
        total, done, parts = job.rollouts * job.n_steps, 0, []
        valid = 0

        def on_steps(count, steps):
            if self.on_progress is not None:
                self.on_progress(done * job.n_steps + count * steps, total)

        for _, arrays in simulate_chunks(job, list(range(job.n_chunks)), mesh, on_steps,
                                          to_host=False):  # fmt: skip
            parts.append(reduce(data.widen(arrays), head))
            done += int(arrays["valid"].shape[0])
            valid += int(np.sum(arrays["valid"]))
        head["counts"] = {"rollouts": job.rollouts, "valid": valid, "invalid": job.rollouts - valid}
        return head, parts

    @staticmethod
    def on_device(job: SimJob, save_to=None, processes: int = 1) -> bool:
        """Whether ``job`` can be simulated and reduced on the device, never written.

        Not with sim-to-real factors (they apply on the host: ``simjob._log_factors``),
        nor when the dataset is also to be written (``save_to``), nor in a job of several
        processes (each simulates its chunks into a dataset that every one then reads).
        """
        return not job.randomization and save_to is None and processes == 1
