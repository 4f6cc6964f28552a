"""How a process that has run our FMUs ends."""
import logging
import sys


def exit_after_fmus(code: int) -> None:
    """End a process that has run our FMUs: Python's atexit handlers run, then the process exits
    without the C-level teardown. pythonfmu's library can corrupt the heap while the process is
    torn down after an FMU has run in it ("corrupted double-linked list", about 1 exit in 20
    here; PythonFMU issue #228), which turns a finished, successful run into an abort."""
    import atexit
    import os

    atexit._run_exitfuncs()
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
