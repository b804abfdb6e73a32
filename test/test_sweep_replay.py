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
A sweep row replayed as a full DDS lock-step run (``ismc_sweep --replay`` → ``ismc_run``).

The lock-step run over DDS equals the ROS-free scalar simulation to 1e-9, and the batch equals
the scalar loop to 1e-9 for the nominal law and ISMC with φ > 0, so the replayed metrics equal
the row's.  (Rows of the pure relay φ = 0 agree in the metrics only, see test_batch.py.)
"""

import json
from pathlib import Path

from ismc_controller.sweep import engine as sweep
from ismc_controller.sweep.spec import parse_sweep_spec
from ismc_controller.tools import sweep as sweep_tool
import pytest
import yaml

pq = pytest.importorskip('pyarrow.parquet')
pytestmark = [pytest.mark.ros, pytest.mark.slow]

SPEC = """
name: replayed
base: paper_c
seed: 3
set: {plant.duration: 2.0, controller.phi: 0.05}
axes:
  mode: {values: [ismc, nominal]}
  plant.initial_theta: {uniform: [0.0, 0.5]}
"""
COMPARED = ('rms_position_error', 'max_position_error', 'final_position_error',
            'max_abs_s1', 'max_abs_s2', 'max_abs_v', 'max_abs_w', 'control_total_variation')


@pytest.mark.timeout(240)
def test_replayed_rows_have_the_rows_metrics(tmp_path):
    spec = parse_sweep_spec(yaml.safe_load(SPEC), None, SPEC)
    out = tmp_path / 'sweep'
    sweep.run_sweep(spec, out, scheduler='synchronous', plots=False, progress=False)
    rows = pq.read_table(out / sweep.RESULTS).to_pylist()
    assert [r['controller.mode'] for r in rows] == ['ismc', 'nominal']
    for row in rows:
        run_dir = tmp_path / f'row{row["index"]}'
        assert sweep_tool.main(['--replay', str(out), str(row['index']), '--out', str(run_dir),
                                '--no-record']) == 0
        measured = json.loads((run_dir / 'metrics.json').read_text(encoding='utf-8'))
        metrics = measured['metrics']
        assert metrics['samples'] == row['samples']
        for key in COMPARED:
            assert metrics[key] == pytest.approx(row[key], rel=1e-8, abs=1e-12), key
        replayed = yaml.safe_load((run_dir / 'scenario.yaml').read_text(encoding='utf-8'))
        # Parameters files key each node as /**/<node> (they apply in any namespace).
        sections = {key.split('/')[-1]: value['ros__parameters']
                    for key, value in replayed.items()}
        assert sections['sim_plant']['initial_theta'] == row['plant.initial_theta']
        assert sections['ismc_controller']['surface_guard'] == 0.0


def test_replay_of_a_missing_row_is_a_clear_error(tmp_path, capsys):
    spec = parse_sweep_spec(yaml.safe_load(SPEC), None, SPEC)
    sweep.run_sweep(spec, tmp_path, scheduler='synchronous', plots=False, progress=False)
    assert sweep_tool.main(['--replay', str(tmp_path), '7']) == 2
    assert 'no row with index 7' in capsys.readouterr().err
    assert sweep_tool.main(['--replay', str(Path(tmp_path) / 'nowhere'), '0']) == 2
