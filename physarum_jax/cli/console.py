"""The ``physarum-jax`` console command.  Ctrl-C is taken over here, before the CLI, NumPy and
JAX are imported, so that an interrupt at any moment after start-up gives one line, exit
status 130 and no half-written file (errors.on_sigint)."""
import signal

from ..errors import on_sigint


def main():
    signal.signal(signal.SIGINT, on_sigint)
    from .main import main as cli_main
    return cli_main()
