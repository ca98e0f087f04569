"""Claims on this host's ROS domains: a run id or a namespace held for a process's life, a free domain id.

One mechanism for both: an exclusive ``flock`` on a file in the temp directory, held as long as the file
descriptor is open.  Two claimants on one host cannot both hold a claim, whatever the DDS discovery has
seen so far (under load a participant may take tens of seconds to see another); the kernel releases an
flock when its process dies, so a killed claimant leaves nothing stale.  With
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the default, env.sh) every participant of a domain is on this
host, so a claim is complete; across hosts the graph checks remain (the plant's clash check, the harness'
foreign-node check).

* :class:`DomainClaim` — a key (``run_<run id>``, ``plant/<namespace>``) on the current ROS_DOMAIN_ID;
  the harness claims its run id (:func:`claim_run_id`), plant_node its namespace (one time master each).
* :func:`claim_free_domain` — a whole ROS_DOMAIN_ID in ``first..last`` nobody on this host holds (the test
  fixtures give every graph test its own domain; two checkouts' test runs share the lock files).

Users: amb_common.harness and amb_plant.plant_node import this module; neither imports the other.
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import os
import re
import tempfile
from pathlib import Path

from amb_common.profiles import ProfileError

CLAIM_DIR = Path(tempfile.gettempdir()) / 'amb-runs'                    # DomainClaim's lock files
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'amb-ros-domain-locks'   # claim_free_domain's, one per domain id
# Fast DDS's ports are 7400 + 250·domain + 2·participant + 10/11: above domain 101 they fall inside Linux's
# ephemeral range (32768-60999), where any client socket may hold them (the ROS 2 docs' "safe" range is 0-101)
DOMAIN_MIN, DOMAIN_MAX = 1, 101


def _try_lock(path: Path) -> int | None:
    """An open descriptor of ``path`` holding its exclusive flock, or None if another process holds it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise
        return None
    return fd


class ClaimTaken(Exception):
    """Another process holds a :class:`DomainClaim`: ``holder`` is its text (``pid N, ...``)."""

    def __init__(self, holder: str, path: Path, domain: str):
        super().__init__(holder)
        self.holder = holder
        self.path = path
        self.domain = domain


class RunClash(ProfileError):
    """The run id is in use on this ROS domain: nothing was started."""


class DomainClaim:
    """An exclusive claim on ``key`` on this host's ROS domain: a lock file held for the claimant's life.

    ``holder`` is written into the file for the refusal of a later claimant.  Raises :class:`ClaimTaken`
    (with the holder's text) if another process holds it.  :meth:`release` removes the file while still
    holding the lock, so a later claimant makes a fresh one.
    """

    def __init__(self, key: str, holder: str = ''):
        self.domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
        self.path = CLAIM_DIR / f'domain{self.domain}_{re.sub(r"[^A-Za-z0-9_]", "_", key)}.lock'
        self.fd = _try_lock(self.path)
        if self.fd is None:
            try:
                held_by = self.path.read_text(errors='replace').strip()[:200]
            except OSError:
                held_by = ''
            raise ClaimTaken(held_by or 'another process', self.path, self.domain) from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, (f'pid {os.getpid()}' + (f', {holder}' if holder else '')).encode())

    def release(self) -> None:
        if self.fd is not None:
            try:
                self.path.unlink()      # while still locked: a later claimant makes a fresh file
            except OSError:
                pass
            os.close(self.fd)
            self.fd = None


def claim_run_id(run_id: str) -> DomainClaim:
    """The run id's claim on this ROS domain, or :class:`RunClash` naming the holder."""
    try:
        return DomainClaim(f'run_{run_id}')
    except ClaimTaken as taken:
        raise RunClash('run_id', f'run id {run_id!r} is in use on ROS_DOMAIN_ID {taken.domain} by {taken.holder} '
                                 f'(lock {taken.path}); choose another run id') from None


class DomainLock:
    """A ROS_DOMAIN_ID held by this process (:func:`claim_free_domain`); ``release()`` or ``with`` frees it."""

    def __init__(self, domain: int, fd: int):
        self.domain = domain
        self._fd: int | None = fd

    def release(self) -> None:
        # the file stays: unlinking it would let two later claimants lock two different inodes of one path
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> 'DomainLock':
        return self

    def __exit__(self, *_exc) -> None:
        self.release()


def claim_free_domain(seed_text: str, first: int = DOMAIN_MIN, last: int = DOMAIN_MAX,
                      lock_dir: Path = DOMAIN_LOCK_DIR) -> DomainLock:
    """Lock a ROS domain id in ``first..last`` that no process on this host holds.

    The search starts at a hash of ``seed_text`` and this pid (so concurrent claimants rarely probe the same
    ids) and takes the first free one.  Raises RuntimeError if every id is held.
    """
    span = last - first + 1
    start = int(hashlib.sha1(f'{seed_text}:{os.getpid()}'.encode()).hexdigest(), 16) % span
    for k in range(span):
        domain = first + (start + k) % span
        fd = _try_lock(Path(lock_dir) / f'{domain}.lock')
        if fd is not None:
            return DomainLock(domain, fd)
    raise RuntimeError(f'all ROS domain ids {first}..{last} are locked in {lock_dir}')


__all__ = ['CLAIM_DIR', 'ClaimTaken', 'DOMAIN_LOCK_DIR', 'DOMAIN_MAX', 'DOMAIN_MIN', 'DomainClaim', 'DomainLock',
           'RunClash', 'claim_free_domain', 'claim_run_id']
