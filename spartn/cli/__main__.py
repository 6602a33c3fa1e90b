"""``python -m spartn.cli``."""

from spartn.cli import main

main()
