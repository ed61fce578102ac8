"""What a person looks at: the figures, ``geometry.json``, the HTML viewer and the GIF.

A layer above the working layers and below ``scenario`` (whose ``Run.write`` asks it for a run's
figures and geometry) and ``app`` (``flexlink view``).  It draws from arrays, a run's files and the
model's geometry, and never parses or runs a scenario:

- ``viewer``: ``geometry.json`` of a run, a plan and an FE comparison; reading a run directory back;
  the ``flexlink view`` page and its ``--gif``;
- ``page``: the page's HTML and script (self-contained, no network);
- ``plots``: the PNG figures of a run, a controller, a plan and a study (matplotlib imported only
  to draw).
"""
