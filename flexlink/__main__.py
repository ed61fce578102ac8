"""``python -m flexlink``: the command line (the same as the ``flexlink`` script)."""

import sys

try:
    from flexlink.runtime.app.cli import main
except KeyboardInterrupt:  # Ctrl-C while the libraries load: the same line and code as during a run
    print("flexlink: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
