"""Where a process keeps the FMUs it extracts (libcosim's file_cache): one folder per process
under one cache root, owned by that process and removed when it exits; a folder whose owner was
killed is reclaimed by the next process that opens the cache.

Layout of the root ($HYDROARM_CACHE_DIR, else <tempdir>/hydroarm-runs-<uid>):

    <pid>.<random>.lock   held with flock(LOCK_EX) by its owner for the owner's whole life
    <pid>.<random>/       the owner's folder: one sub-folder per FMU, keyed by its sha256

The kernel releases a flock when its holder dies, however it dies (SIGKILL, a crash, the OOM
killer), so "this lock can be taken" means "its owner is gone", race-free across processes:
a new process takes every lock it can, removes that owner's folder and then the lock.
An owner removes its folder at exit (atexit: a normal end, sys.exit, and Ctrl-C, which
ends the process through KeyboardInterrupt or the run's interrupt flag, core/interrupt.py;
multiprocessing's exit handlers in a child it started, which ends without atexit).

A folder and a store belong to the process that made them (their pid). A forked child starts
with neither (os.register_at_fork): its first use makes its own folder, its exit removes only
that, and the parent's, with the parent's lock, are left as they are.

An extraction is written into a temporary folder beside its place and renamed into it
(atomic), under a flock of the entry's lock file: two processes that share a store's folder
never see half an FMU, and one of them extracts it (core/system.py, extracted_fmu).

FmuStore maps sha256 -> (extracted folder, model description, bytes on disk). The process's
store (fmu_store()) has no size bound; a long-lived Dask worker installs a bounded one
(campaigns/worker_cache.py) with use_store(), whose least recently used entries are removed
when a new one would exceed the bound, except those a run of this process holds (hold_fmus()).
"""
import atexit
import errno
import fcntl
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

CACHE_DIR_ENV = "HYDROARM_CACHE_DIR"


def cache_root() -> Path:
    """$HYDROARM_CACHE_DIR, else <tempdir>/hydroarm-runs-<uid> (one per user: another user's
    processes can neither be reclaimed nor block ours)."""
    env = os.environ.get(CACHE_DIR_ENV)
    return Path(env) if env else Path(tempfile.gettempdir()) / f"hydroarm-runs-{os.getuid()}"


def folder_bytes(folder: Path) -> int:
    """Sum of the sizes (bytes) of the files under folder (0 if it does not exist)."""
    total = 0
    for dirpath, _, files in os.walk(folder):
        for name in files:
            try:
                total += os.lstat(os.path.join(dirpath, name)).st_size
            except FileNotFoundError:  # removed meanwhile
                pass
    return total


def reclaim_dead_owners(root: Path, prefix: str = "", owners=None) -> list:
    """Remove the folder and lock of every owner under root that is gone (its lock can be
    taken); returns the folders removed. A live owner's lock cannot be taken: it is skipped.
    prefix: only the owners whose names start with it; owners: else a compiled regex that
    their lock files' names match whole (owned_folder's)."""
    removed = []
    try:
        names = os.listdir(root)
    except FileNotFoundError:
        return removed
    for name in names:
        if not name.endswith(".lock") or not name.startswith(prefix):
            continue
        if owners is not None and not owners.fullmatch(name):
            continue
        lock_path = root / name
        try:
            fd = os.open(lock_path, os.O_RDWR)
        except FileNotFoundError:  # its owner or another reclaimer removed it meanwhile
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                    continue  # alive
                raise
            try:  # taken: the owner is dead, unless this lock file was replaced meanwhile
                same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                folder = root / name[: -len(".lock")]
                shutil.rmtree(folder, ignore_errors=True)
                os.unlink(lock_path)  # last: a folder without its lock never exists
                removed.append(folder)
        finally:
            os.close(fd)
    return removed


class ProcessFolder:
    """This process's folder under the cache root, locked while the process lives."""

    def __init__(self, root: Path, prefix: str = "", remove_root: bool = True, owners=None):
        """prefix: of its name and lock's; owners: the lock files of the dead owners it
        reclaims (a regex, reclaim_dead_owners), by default those of the same prefix."""
        self.root = Path(root)
        self.pid = os.getpid()
        self._remove_root = remove_root
        for _ in range(100):  # another process may remove an empty root between our mkdir and mkstemp
            self.root.mkdir(parents=True, exist_ok=True)
            try:
                fd, lock_path = tempfile.mkstemp(prefix=f"{prefix}{self.pid}.", suffix=".lock", dir=self.root)
            except FileNotFoundError:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:  # a reclaimer may have taken the new lock before we did and removed it
                if os.stat(lock_path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        else:
            raise OSError(f"cannot create a locked folder under the cache root {self.root}")
        self._lock_fd = fd
        self.lock_path = Path(lock_path)
        self.path = self.lock_path.with_suffix("")
        self.path.mkdir()
        reclaim_dead_owners(self.root, prefix if owners is None else "", owners)

    def remove(self) -> None:
        """Remove the folder, then its lock, then the root if no one else uses it (in its owner
        only: in another process, disown)."""
        if self._lock_fd is None:
            return
        if self.pid != os.getpid():
            self.disown()
            return
        shutil.rmtree(self.path, ignore_errors=True)
        try:
            os.unlink(self.lock_path)
        except FileNotFoundError:
            pass
        os.close(self._lock_fd)
        self._lock_fd = None
        if not self._remove_root:
            return
        try:
            self.root.rmdir()  # only if empty: leave the temp folder as we found it
        except OSError:
            pass

    def disown(self) -> None:
        """In a forked child: close the child's copy of the owner's lock, touching nothing on
        disk. A flock belongs to the open file, shared with the parent: closing one copy keeps
        the parent's lock (LOCK_UN would release it), and the child no longer keeps it alive
        after the parent dies (so the parent's folder can be reclaimed then)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None


def owned_folder(parent: Path, prefix: str, owners=None) -> ProcessFolder:
    """A new folder parent/<prefix><pid>.<random> owned by this process as the cache's process
    folder is (its lock held until remove()), after removing those whose owner was killed: of
    the same prefix, or whose locks' names match the regex `owners`: a run's staging folder
    beside its --out (core/results.py). parent stays."""
    return ProcessFolder(parent, prefix, remove_root=False, owners=owners)


_PROCESS_FOLDER = None
_LOCK = threading.RLock()


def process_folder() -> ProcessFolder:
    """This process's folder, created (and the dead owners' reclaimed) at the first call; a
    forked child gets its own."""
    global _PROCESS_FOLDER
    _forget_another_process()
    with _LOCK:
        if _PROCESS_FOLDER is None:
            _PROCESS_FOLDER = ProcessFolder(cache_root())
            _remove_at_multiprocessing_exit()
        return _PROCESS_FOLDER


def _remove_at_multiprocessing_exit() -> None:
    """A child that multiprocessing started (a Pool worker, a Process) ends with os._exit after
    multiprocessing's own exit handlers, not atexit: remove the folder in one of those too."""
    import multiprocessing
    import multiprocessing.util

    if multiprocessing.parent_process() is not None:
        multiprocessing.util.Finalize(None, remove_process_folder, exitpriority=0)


def _forget_another_process() -> None:
    """If the folder or the store were made by another process (this is a child forked without
    the at-fork hook: a fork from C), start this process's own, leaving theirs on disk."""
    if (_PROCESS_FOLDER is not None and _PROCESS_FOLDER.pid != os.getpid()) or _STORE.pid != os.getpid():
        _after_fork_in_child()


# The descriptors of the extraction locks this process holds (FmuStore.extraction_lock). A flock
# is released only when every descriptor of its open file is closed: a child forked while one is
# held closes its copies, or the parent's lock would outlive the parent's release.
_EXTRACTION_FDS = set()


def _after_fork_in_child() -> None:
    """A forked child keeps no reference to the parent's folder, store or locks (a lock held by
    another thread of the parent at the fork would never be released in the child); its store
    has the parent's bound."""
    global _PROCESS_FOLDER, _STORE, _LOCK
    _LOCK = threading.RLock()
    for fd in list(_EXTRACTION_FDS):
        try:
            os.close(fd)  # the child's copy only: the parent's lock stays held
        except OSError:
            pass
    _EXTRACTION_FDS.clear()
    if _PROCESS_FOLDER is not None and _PROCESS_FOLDER.pid != os.getpid():
        _PROCESS_FOLDER.disown()
        _PROCESS_FOLDER = None
    if _STORE.pid != os.getpid():
        _STORE = FmuStore(max_bytes=_STORE.max_bytes)


@atexit.register
def remove_process_folder() -> None:
    """Remove this process's folder (atexit; also for tests). A second Ctrl-C during the removal
    is ignored, so that it cannot leave half a folder behind."""
    global _PROCESS_FOLDER
    _forget_another_process()
    folder = _PROCESS_FOLDER
    if folder is None:
        return
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        _STORE.clear()
        folder.remove()
        _PROCESS_FOLDER = None
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


class FmuStoreFull(OSError):
    """An FMU does not fit in a bounded store beside the ones a run holds."""


class FmuStore:
    """sha256 -> {"dir": extracted folder, "md": model description, "file": FMU file or None,
    "bytes": size on disk}, in sub-folders of one folder it owns (created when first needed).

    max_bytes: None, or the bound on the bytes on disk of every entry together. Adding an entry
    first removes the least recently used entries that no run holds until the new one fits;
    if it cannot fit beside the held ones, FmuStoreFull names the sizes."""

    def __init__(self, folder=None, max_bytes=None):
        self._folder = Path(folder) if folder else None
        self.max_bytes = max_bytes
        self.entries = {}  # insertion order = least recently used first
        self.held = {}  # sha256 -> number of hold_fmus scopes holding it
        self.peak_bytes = 0  # the most bytes ever on disk at once (after an addition)
        self.evicted = 0
        self.lock = threading.RLock()
        self._local = threading.local()
        self.pid = os.getpid()

    @property
    def folder(self) -> Path:
        if self._folder is None:
            self._folder = process_folder().path
        self._folder.mkdir(parents=True, exist_ok=True)
        return self._folder

    @property
    def bytes(self) -> int:
        return sum(entry["bytes"] for entry in self.entries.values())

    def get(self, sha: str):
        """The entry of sha256 (marked as used now and held by the current scope), or None."""
        with self.lock:
            entry = self.entries.pop(sha, None)
            if entry is not None:
                self.entries[sha] = entry  # most recently used last
                self._hold(sha)
            return entry

    def entry_folder(self, sha: str) -> Path:
        return self.folder / sha

    @contextmanager
    def extraction_lock(self, sha: str):
        """Held while one process writes the entry of sha256 (flock on <entry>/extract.lock):
        across processes, what store.lock is across the threads of one."""
        folder = self.entry_folder(sha)
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / "extract.lock", os.O_RDWR | os.O_CREAT, 0o600)
        _EXTRACTION_FDS.add(fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            _EXTRACTION_FDS.discard(fd)
            os.close(fd)  # releases the flock

    def make_room(self, sha: str, more_bytes: int) -> None:
        """Before writing more_bytes into the entry of sha256: remove what must go so that the
        store stays within its bound on disk while they are written."""
        with self.lock:
            entry = self.entries.pop(sha, None)
            self._make_room((entry["bytes"] if entry else 0) + more_bytes, sha)  # FmuStoreFull: the entry is gone
            if entry is not None:
                self.entries[sha] = entry

    def put(self, sha: str, **fields) -> dict:
        """Record (or update) the entry of sha256 from what is now in entry_folder(sha); make
        room for it first if the store is bounded."""
        with self.lock:
            entry = self.entries.pop(sha, {"dir": None, "md": None, "file": None})
            entry.update(fields)
            entry["bytes"] = folder_bytes(self.entry_folder(sha))
            self._make_room(entry["bytes"], sha)
            self.entries[sha] = entry
            self._hold(sha)
            self.peak_bytes = max(self.peak_bytes, self.bytes)
            return entry

    def _make_room(self, needed: int, sha: str) -> None:
        if self.max_bytes is None:
            return
        for old in list(self.entries):
            if self.bytes + needed <= self.max_bytes:
                return
            if old != sha and not self.held.get(old):
                self.remove(old)
                self.evicted += 1
        if self.bytes + needed > self.max_bytes:
            shutil.rmtree(self.entry_folder(sha), ignore_errors=True)
            raise FmuStoreFull(f"FMU {sha[:12]} ({needed} bytes on disk) does not fit in the FMU cache bound "
                               f"max_bytes = {self.max_bytes} beside the {self.bytes} bytes the running samples hold")

    def remove(self, sha: str) -> None:
        """Forget the entry and, in the store's own process, remove its folder: first renamed
        away (atomic), so that no process ever finds half an entry under its name."""
        with self.lock:
            self.entries.pop(sha, None)
            if self.pid != os.getpid():
                return
            folder = self.entry_folder(sha)
            doomed = folder.with_name(f".removed-{sha}-{os.urandom(4).hex()}")
            try:
                os.rename(folder, doomed)
            except FileNotFoundError:
                return
            shutil.rmtree(doomed, ignore_errors=True)

    def clear(self) -> None:
        """Remove every entry and the store's own folder if it is not the process folder."""
        with self.lock:
            for sha in list(self.entries):
                self.remove(sha)
            self.held.clear()
            if self.pid != os.getpid():
                return
            if self._folder is not None and (_PROCESS_FOLDER is None or self._folder != _PROCESS_FOLDER.path):
                shutil.rmtree(self._folder, ignore_errors=True)

    def _hold(self, sha: str) -> None:
        scope = getattr(self._local, "scope", None)
        if scope is not None and sha not in scope:
            scope.add(sha)
            self.held[sha] = self.held.get(sha, 0) + 1

    @contextmanager
    def holding(self):
        """While inside, every entry this thread gets or puts stays in the store (nested
        scopes share the outermost)."""
        if getattr(self._local, "scope", None) is not None:
            yield
            return
        self._local.scope = set()
        try:
            yield
        finally:
            with self.lock:
                for sha in self._local.scope:
                    self.held[sha] -= 1
                    if not self.held[sha]:
                        del self.held[sha]
                self._local.scope = None


_STORE = FmuStore()


def fmu_store() -> FmuStore:
    """The store the runs of this process use now."""
    _forget_another_process()
    return _STORE


def use_store(store: FmuStore) -> FmuStore:
    """Make `store` the process's store (a worker plugin's bounded one); returns the previous,
    whose entries are removed."""
    global _STORE
    with _LOCK:
        previous, _STORE = _STORE, store
    previous.clear()
    return previous


def hold_fmus():
    """Context manager: the FMUs this thread extracts or writes inside stay on disk until it
    ends (a run's), whatever the store's bound."""
    return fmu_store().holding()


os.register_at_fork(after_in_child=_after_fork_in_child)
