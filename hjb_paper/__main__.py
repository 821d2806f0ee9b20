"""``python -m hjb_paper COMMAND ...``: ``sim COMMAND ...`` with the paper's commands."""

import sys

from hjb_paper.cli import main

sys.exit(main())
