"""amb_common.run_claim: a claim is exclusive while held, refused with its holder's text, free after release
or after its process died; claim_free_domain hands concurrent claimants different domain ids."""
import os
import subprocess
import sys
import uuid

import pytest

from amb_common import run_claim
from amb_common.run_claim import ClaimTaken, DomainClaim, RunClash, claim_free_domain, claim_run_id


@pytest.fixture
def claim_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(run_claim, 'CLAIM_DIR', tmp_path)
    monkeypatch.setenv('ROS_DOMAIN_ID', '77')
    return tmp_path


def test_a_held_claim_refuses_a_second_claimant_naming_the_holder(claim_dir):
    first = DomainClaim('plant/ns', 'plant_node of run r1')
    with pytest.raises(ClaimTaken) as taken:
        DomainClaim('plant/ns')
    assert taken.value.holder == f'pid {os.getpid()}, plant_node of run r1'
    assert taken.value.domain == '77' and taken.value.path == first.path
    assert first.path.name == 'domain77_plant_ns.lock'
    first.release()
    assert not first.path.exists()
    DomainClaim('plant/ns').release()            # free again


def test_a_claim_is_per_domain(claim_dir, monkeypatch):
    first = DomainClaim('run_x')
    monkeypatch.setenv('ROS_DOMAIN_ID', '78')
    DomainClaim('run_x').release()               # another domain: no clash
    first.release()


def test_a_run_id_clash_is_a_profile_error_naming_run_id(claim_dir):
    held = claim_run_id('amb_abc')
    with pytest.raises(RunClash) as clash:
        claim_run_id('amb_abc')
    assert clash.value.parameter == 'run_id'
    assert "run id 'amb_abc' is in use on ROS_DOMAIN_ID 77" in str(clash.value)
    held.release()


def test_a_dead_claimant_leaves_nothing_stale(claim_dir):
    key = f'k{uuid.uuid4().hex[:6]}'
    code = ('import os, sys; from amb_common import run_claim; from pathlib import Path; '
            f'run_claim.CLAIM_DIR = Path({str(claim_dir)!r}); run_claim.DomainClaim({key!r}); os._exit(0)')
    subprocess.run([sys.executable, '-c', code], check=True, env=dict(os.environ, ROS_DOMAIN_ID='77'))
    DomainClaim(key).release()                   # the kernel dropped the dead process's flock


def test_claim_free_domain_gives_concurrent_claimants_different_ids(tmp_path):
    locks = [claim_free_domain('same seed', 1, 3, tmp_path) for _ in range(3)]
    assert sorted(lock.domain for lock in locks) == [1, 2, 3]
    with pytest.raises(RuntimeError, match='all ROS domain ids 1..3 are locked'):
        claim_free_domain('same seed', 1, 3, tmp_path)
    locks[1].release()
    with claim_free_domain('same seed', 1, 3, tmp_path) as again:
        assert again.domain == locks[1].domain
    for lock in locks:
        lock.release()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['1.lock', '2.lock', '3.lock']   # files stay
