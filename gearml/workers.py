"""Worker processes that end with the process that started them.

The process pools of model training start their workers from a forkserver,
so a worker's parent is the forkserver, not the command. When the command is killed outright
(SIGKILL, an out-of-memory kill) nothing tells the workers: they would wait on their task queue for
ever, holding memory and the caller's output pipes. :func:`exit_with_parent` (a pool initializer)
watches the command's process id and ends the worker within about a second of it going away.
"""

from __future__ import annotations

import os
import threading
import time

PARENT_POLL_S = 1.0


def exit_with_parent(parent_pid: int, ignore_sigint: bool = False) -> None:
    """Pool initializer: end this worker (``os._exit``) once ``parent_pid`` no longer exists.
    ``ignore_sigint``: Ctrl-C is the parent's to handle (one line on the command line), not every
    worker's (each would print its own KeyboardInterrupt traceback)."""
    if ignore_sigint:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            try:
                os.kill(parent_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # exists, owned by another user (cannot happen for our parent)
                pass

    threading.Thread(target=watch, name="gearml-exit-with-parent", daemon=True).start()
