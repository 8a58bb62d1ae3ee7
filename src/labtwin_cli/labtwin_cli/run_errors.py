"""The errors of `labtwin run` (labtwin_cli.runner), raised from the scenario checks, the
spawner and the supervision alike: one line each, printed as the run's FAILED or INTERRUPTED."""


class RunError(RuntimeError):
    """The run failed: a node died, the calibration failed, or it was interrupted."""


class RunInterrupted(RunError):
    """Ctrl-C: the run was stopped cleanly before it finished."""
