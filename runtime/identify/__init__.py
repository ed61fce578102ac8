"""System identification: output-error least squares on the generated model (``fit``), with exact
sensitivities of the simulated samples (``sensitivity``)."""
