# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""
``ismc_sweep`` on Dask: the embedded LocalCluster and a real cluster give the local table.

The cluster test starts a real ``dask scheduler`` and two ``dask worker`` processes, all bound
to 127.0.0.1 (no traffic leaves loopback), points the sweep at the scheduler's address, and
compares the table with the one computed in this process.
"""

import os
from pathlib import Path
import subprocess
import sys
import time

from ismc_controller.sweep import engine as sweep
from ismc_controller.sweep.spec import parse_sweep_spec
from ismc_controller.tools import sweep as sweep_tool
import pytest
import yaml

pytest.importorskip('dask.distributed')
pq = pytest.importorskip('pyarrow.parquet')
pytestmark = pytest.mark.slow

REPO_ROOT = Path(__file__).resolve().parents[1]
SPEC = """
name: engines
base: paper_b
seed: 5
samples: 4
set: {plant.duration: 1.0}
axes:
  controller.m1: {values: [1.0, 3.0]}
  plant.initial_x: {uniform: [1.5, 2.5]}
check: paper_b
"""


def _spec():
    return parse_sweep_spec(yaml.safe_load(SPEC), None, SPEC)


def _run(spec, out, **engine):
    sweep.run_sweep(spec, out, chunk_size=3, plots=False, progress=False, **engine)
    return pq.read_table(out / sweep.RESULTS)


def test_local_cluster_gives_the_synchronous_table(tmp_path):
    spec = _spec()
    local = _run(spec, tmp_path / 'local', workers=2)
    assert local.equals(_run(spec, tmp_path / 'synchronous', scheduler='synchronous'))
    summary = (tmp_path / 'local' / sweep.SUMMARY).read_text(encoding='utf-8')
    assert '"kind": "local"' in summary and '"workers": 2' in summary


@pytest.mark.extended
@pytest.mark.timeout(420)
def test_a_real_cluster_on_loopback_gives_the_local_table(tmp_path):
    scheduler_file = tmp_path / 'scheduler.json'
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))   # the workers import this source tree
    processes = [subprocess.Popen(
        [sys.executable, '-m', 'distributed.cli.dask_scheduler', '--host', '127.0.0.1',
         '--port', '0', '--no-dashboard', '--scheduler-file', str(scheduler_file)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert scheduler_file.is_file(), 'the scheduler did not start within 60 s'
        for _ in range(2):
            processes.append(subprocess.Popen(
                [sys.executable, '-m', 'distributed.cli.dask_worker', '--scheduler-file',
                 str(scheduler_file), '--host', '127.0.0.1', '--nworkers', '1',
                 '--nthreads', '1', '--no-dashboard'],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(scheduler_file=str(scheduler_file), timeout='30s') as client:
            client.wait_for_workers(2, timeout=180)  # a loaded 2-core machine is slow to spawn
            address = client.scheduler.address
            workers = client.scheduler_info()['workers']
        assert address.startswith('tcp://127.0.0.1:')
        assert all(w.startswith('tcp://127.0.0.1:') for w in workers)
        spec = _spec()
        remote = _run(spec, tmp_path / 'cluster', scheduler=address)
        assert remote.equals(_run(spec, tmp_path / 'synchronous', scheduler='synchronous'))
        summary = (tmp_path / 'cluster' / sweep.SUMMARY).read_text(encoding='utf-8')
        assert '"kind": "cluster"' in summary and '"workers": 2' in summary
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep, 'SCHEDULER_TIMEOUT', 1.0)   # 10 s of the suite's time, else
    spec_file = tmp_path / 'engines.yaml'
    spec_file.write_text(SPEC, encoding='utf-8')
    status = sweep_tool.main([str(spec_file), '--out', str(tmp_path / 'out'), '--scheduler',
                              'tcp://127.0.0.1:9', '--no-progress'])
    assert status == 2
    assert 'cannot reach the Dask scheduler at tcp://127.0.0.1:9' in capsys.readouterr().err
