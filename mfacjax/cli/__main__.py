import sys

from mfacjax.cli import main

sys.exit(main())
