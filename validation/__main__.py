"""``python -m validation measure BED.npz [--margin K] [--contact-tol T] [--rdf]``."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
