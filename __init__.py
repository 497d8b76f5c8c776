"""armcal: camera-to-robot-arm (hand-eye) calibration for Universal Robots cells.

This file is the ``armcal`` package itself: ``pyproject.toml`` maps the package onto the
repository root (``package-dir = {"armcal" = "."}``), so its subpackages are the top-level
folders (``armcal.core``, ``armcal.solver``, ``armcal.drivers``, ``armcal.capture``,
``armcal.configs``; docs/design.md, "Layout").

The names below are the library's use cases, for scripts and notebooks::

    import armcal
    armcal.import_images(images, poses, board_file, session)
    solved = armcal.solve_session(session, armcal.SolveRequest(n_bootstrap=100))

Each is imported when first used (module ``__getattr__``), so ``import armcal`` and
``armcal --help`` load none of them (no numpy, no scipy: docs/design.md, "Start-up cost").
"""

from __future__ import annotations

from importlib import import_module

#: Public name -> the module that defines it.
SURFACE = {
    "ArmcalError": "armcal.core.errors",
    "InputError": "armcal.core.errors",
    "Setup": "armcal.core.frames",
    "BoardSpec": "armcal.solver.board",
    "Intrinsics": "armcal.solver.camera_model",
    "load_session": "armcal.capture.store.session",
    "load_calibration": "armcal.capture.store.calibration_file",
    "import_images": "armcal.capture.workflows.importing",
    "SolveRequest": "armcal.capture.workflows.offline",
    "solve_session": "armcal.capture.workflows.offline",
    "validate_session": "armcal.capture.workflows.validate",
    "SilentUI": "armcal.capture.workflows.ui",
}

__all__ = ["__version__", *SURFACE]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("armcal")
        except PackageNotFoundError:  # a source tree that is not installed
            return "unknown"
    if name in SURFACE:
        value = getattr(import_module(SURFACE[name]), name)
        globals()[name] = value  # once: the next lookup does not come here
        return value
    raise AttributeError(f"module 'armcal' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
