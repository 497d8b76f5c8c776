"""What ``armcal --version`` says: the installed armcal's version, as a session header records
it (:func:`~armcal.capture.store.session.software_versions`)."""

from __future__ import annotations

from armcal.capture.store.session import software_versions


def armcal_version() -> str:
    """The installed distribution's version (``"unknown"`` in a source tree not installed)."""
    return software_versions()["armcal"]
