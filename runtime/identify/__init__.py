"""System identification: output-error least squares on the generated model (``fit``) over the
problem of ``problem`` (records, unknowns, weighted residuals, exact Jacobian), with exact sensitivities
of the simulated samples (``sensitivity``), Wald and profile intervals (``intervals``), the fit's set-up
(``experiment``) and ERA modal estimates of free-vibration records (``modal``)."""
