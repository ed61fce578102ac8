"""The command line: the parser (``cli``), the commands (``commands``), one-line errors and exit codes
(``errors``), the atomic ``--out`` directory (``outdir``) and the commands' thin halves."""
