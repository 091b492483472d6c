"""Hypothesis profiles for the generated shots (tests/generated), picked by the env var HYPOTHESIS_PROFILE.

- ``ci`` (the default, ``make test``): a fixed set of examples (``derandomize``: the same shots on every run and
  machine), few enough for the whole folder to stay under ~3 minutes on a 2-core machine; no shrinking (a failure
  is printed whole). CI starts from a clean clone, so it keeps no database: the fixed seed is what repeats.
- ``fuzz`` (``make fuzz``): many more random examples; counter-examples are kept in ``.hypothesis/`` (Hypothesis'
  database) and replayed first on the next run. A shrunk counter-example becomes a test in test_regressions.py.
  ``GENERATED_SHRINK=0`` leaves shrinking out (a slow shot's shrinking can take many minutes).

The profiles are registered under their own names (``generated-ci``, ``generated-fuzz``) and applied only to
these tests (``PROFILE``), so the rest of the suite's Hypothesis settings are left alone.
"""

from __future__ import annotations

import os
from pathlib import Path

from hypothesis import HealthCheck, Phase, settings
from hypothesis.database import DirectoryBasedExampleDatabase

ROOT = Path(__file__).resolve().parents[2]
_common = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                                       HealthCheck.data_too_large, HealthCheck.filter_too_much]}
# ci does not shrink: a generated shot takes seconds, and shrinking one can take many minutes (the failure is
# printed whole, with the blob to replay it; `make fuzz` shrinks)
settings.register_profile("generated-ci", max_examples=int(os.environ.get("GENERATED_EXAMPLES", "14")),
                          derandomize=True, database=None, print_blob=True,
                          phases=[Phase.explicit, Phase.generate], **_common)
# GENERATED_SHRINK=0: fuzz without shrinking (a failure printed whole at once, to read or replay by its blob)
_fuzz_phases = ([Phase.explicit, Phase.reuse, Phase.generate] if os.environ.get("GENERATED_SHRINK") == "0"
                else list(Phase))
settings.register_profile("generated-fuzz", max_examples=int(os.environ.get("GENERATED_EXAMPLES", "300")),
                          database=DirectoryBasedExampleDatabase(str(ROOT / ".hypothesis" / "generated")),
                          print_blob=True, phases=_fuzz_phases, **_common)
PROFILE = settings.get_profile("generated-" + os.environ.get("HYPOTHESIS_PROFILE", "ci"))
