"""``python -m capture`` runs the armcal command line."""

from capture.cli import main

main()
