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
Bag corruption fuzz: every damaged copy gives exit 2 and one line, or the intact verdict.

Damage is drawn by hypothesis (derandomized: the same examples every run) from
:mod:`ismc_controller.faults.bag_fuzz`; ``make robustness`` runs 200 seeded copies.
"""

import pathlib
import subprocess
import sys

from ismc_controller.bag.reader import BagError, MCAP_MAGIC
from ismc_controller.bag.recover import recover
from ismc_controller.faults import bag_fuzz
import pytest

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import given, HealthCheck, settings, strategies  # noqa: E402,I100

BAG = pathlib.Path(__file__).resolve().parent.parent / 'bags' / 'paper_b.mcap'
FUZZ = settings(max_examples=12, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@pytest.fixture(scope='module')
def intact(tmp_path_factory):
    path = tmp_path_factory.mktemp('fuzz') / 'copy.mcap'
    data = BAG.read_bytes()
    path.write_bytes(data)
    return data, path, bag_fuzz.check_copy(path)


@FUZZ
@given(kind=strategies.sampled_from(bag_fuzz.KINDS),
       where=strategies.floats(min_value=0.0, max_value=0.999),
       mask=strategies.integers(min_value=1, max_value=255),
       count=strategies.integers(min_value=1, max_value=8))
def test_a_damaged_bag_gives_exit_2_and_one_line_never_a_traceback(
        intact, kind, where, mask, count):
    data, path, verdict = intact
    damaged, what = bag_fuzz.corrupt(data, kind, where, mask, count)
    try:
        path.write_bytes(damaged)
        result = bag_fuzz.check_copy(path, timeout=120)
        assert bag_fuzz.verdict_holds(result, verdict) is None, (what, result)
        if result.code == 2:
            line = result.stderr.strip()
            assert str(path) in line
    finally:
        path.write_bytes(data)


@FUZZ
@given(where=strategies.floats(min_value=0.0, max_value=0.999))
def test_recover_keeps_every_complete_chunk_before_a_truncation(intact, tmp_path, where):
    data, _, _ = intact
    damaged, what = bag_fuzz.corrupt(data, 'truncate', where)
    path = tmp_path / 'cut.mcap'
    path.write_bytes(damaged)
    if len(damaged) < len(MCAP_MAGIC):
        with pytest.raises(BagError, match='not an MCAP file'):
            recover(path)  # nothing to recover: said so
        return
    report = recover(path)
    assert report.chunks_recovered >= bag_fuzz.complete_chunks_before(data, len(damaged)), what


def test_the_reader_refuses_a_chunk_whose_length_differs_from_its_index(intact, tmp_path):
    data, _, _ = intact
    damaged, what = bag_fuzz.corrupt(data, 'huge_length', 0.0)  # the first chunk
    path = tmp_path / 'huge.mcap'
    path.write_bytes(damaged)
    result = bag_fuzz.check_copy(path)
    assert result.code == 2
    assert 'differs from its index' in result.stderr and '(at byte ' in result.stderr


@pytest.mark.parametrize('where', [0.0, 0.5, 0.99])
def test_a_declared_length_of_2_to_the_63_is_never_allocated(intact, tmp_path, where):
    # ismc_check and --recover under a 1 GiB address-space limit: an attempt to allocate the
    # declared 2^63 bytes (or anything near) would fail with MemoryError; both must still
    # give a clear line (exit 2) and --recover a report.
    data, _, _ = intact
    damaged, what = bag_fuzz.corrupt(data, 'huge_length', where)
    path = tmp_path / 'huge.mcap'
    path.write_bytes(damaged)
    script = (
        'import resource, sys\n'
        'resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))\n'
        'from ismc_controller.bag.check.cli import main\n'
        'from ismc_controller.bag.recover import recover\n'
        'code = main([sys.argv[1]])\n'
        'report = recover(sys.argv[1])\n'
        'print("recovered", report.chunks_recovered, file=sys.stderr)\n'
        'sys.exit(code)\n')
    done = subprocess.run([sys.executable, '-c', script, str(path)], capture_output=True,
                          text=True, timeout=300,
                          cwd=pathlib.Path(__file__).resolve().parent.parent)
    assert 'Traceback' not in done.stderr, done.stderr
    assert 'MemoryError' not in done.stderr, done.stderr
    assert done.returncode == 2, (what, done.stdout, done.stderr)
    assert 'recovered' in done.stderr
