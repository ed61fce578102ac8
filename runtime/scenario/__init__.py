"""A scenario, from its TOML to a run and the run's files: the library face of flexlink.

A layer above the working layers (``control``, ``verify``, ``identify``, ``plan``, ``studies``) and
the figures (``view``), below the command line (``app``) and the environments (``envs``):

- ``parse``: the scenario file against the schema (``Scenario``, ``load_scenario``,
  ``parse_scenario``, ``ScenarioError``); ``controllers``: the controller registry;
- ``guards``: the whole-file validation every command applies (``load_checked``, ``validate_input``)
  and the up-front step checks;
- ``run``: one run (``run_scenario`` -> ``Run``; ``Run.write`` writes its directory through
  ``output``); ``api``: ``flexlink.simulate`` (a policy on a scenario's arm);
- ``optimize``: the ``[optimize]`` table, the plan, its replay and its files; ``sweep``: the cases a
  study checks and runs (``run_sweep``).

Nothing here parses a command line or maps a failure to an exit code: that is ``app``'s.
"""
