"""Harnesses for the test suite and the tools, not used by wristctl itself.

Everything here drives wristctl from the outside, on the built-in virtual wrist, to
measure or exercise it:

* :mod:`wristctl.testing.campaign` — the fault campaign (``tools/fault_campaign.py``
  prints its table; the suite checks each reaction);
* :mod:`wristctl.testing.longrun` — the long conical run (``tools/long_run.py``);
* :mod:`wristctl.testing.dwells` — dwell sets computed from a known mechanism
  instead of a recording (calibration tests and ``tools/bench_calibration.py``).
* :mod:`wristctl.testing.repeatability` — the fit repeated over motion-capture noise
  seeds on a virtual plant, its spread against the reported 1σ (the prototype tests).

Nothing in the production modules imports this package.
"""
