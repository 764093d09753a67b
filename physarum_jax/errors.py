"""The exceptions the CLI turns into one clear line: bad input (exit status 2) and faults of
the machine, such as a full disk (exit status 1); and the Ctrl-C handler (exit status 130)."""
import os
import sys


class InputError(ValueError):
    """Bad input: names the file (or argument), the problem and, where it applies, where."""

    def __init__(self, source, problem, where=None):
        self.source = str(source)
        self.problem = problem
        self.where = where
        loc = f" at {where}" if where else ""
        super().__init__(f"{self.source}: {problem}{loc}")


class FaultError(RuntimeError):
    """A fault of the machine while writing ``path`` (a full disk, a file that became
    unwritable): names the file, the system's error and what to do.  Every write is atomic
    (io.write_atomic), so the file, and any checkpoint, is as it was before the write."""

    def __init__(self, path, error: OSError):
        self.path = str(path)
        reason = error.strerror or str(error)
        super().__init__(f"{self.path}: cannot write it ({reason}); free space or make it writable, then rerun "
                         "the same command to resume")


# Ctrl-C in the console command.  Raising KeyboardInterrupt is not safe at every moment: in a
# garbage-collector callback (JAX has one) it is printed as "Exception ignored" and lost, and
# during an extension module's import it can crash the interpreter.  So the handler leaves at
# once, after removing the temporary files of writes in progress (io.write_atomic), the only
# files that could be left half-written, and the output folder's lock file (io.OutputLock).
INTERRUPTED = "physarum-jax: interrupted; rerun the same command to resume"
REMOVE_ON_INTERRUPT: set = set()   # paths: io.write_atomic's open temporaries, held locks


def on_sigint(signum, frame):
    for tmp in list(REMOVE_ON_INTERRUPT):
        try:
            os.unlink(tmp)
        except OSError:
            pass
    print(INTERRUPTED, file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(130)
