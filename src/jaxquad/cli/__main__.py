import sys

from jaxquad.cli import main

sys.exit(main())
