"""The loads process (issue 25): gust loads as a loads engineer runs them.

* :mod:`~flexase.analyses.loads.stations` -- load stations: the model's f1-f3 / M1-M3
  measurements by node set, stations added by a spec, the loads as rows on q2;
* :mod:`~flexase.analyses.loads.monitor` -- per case: each load's peak and minimum with
  their times and the station's other loads at those instants (correlated loads);
* :mod:`~flexase.analyses.loads.tuned` -- tuned discrete 1-cos gusts, U = U_ref (H/H_ref)^(1/6),
  and the bounded worst-case search over H;
* :mod:`~flexase.analyses.loads.spectral` -- the linear PSD answer: load PSDs, A-bar, N0;
* :mod:`~flexase.analyses.loads.runner` -- the trimmed closed loop and the cases on it;
* :mod:`~flexase.analyses.loads.spec` and :mod:`~flexase.analyses.loads.process` -- the loads
  spec file and the whole process (``flexase loads``).
"""
