"""Constants shared by the MuJoCo tests and their fixtures."""

from __future__ import annotations

from sensors.settings import Overrides, SensorSettings

ORIGIN = (47.40, 8.55, 450.0)
# the consumer installation of the calibration targets: hard iron about half the Earth's field (48.4 uT here),
# soft iron with 10 % scale and off-axis terms
HARD_IRON_UT = (21.0, -13.0, 8.0)
SOFT_IRON = ((1.10, 0.05, -0.03), (0.05, 0.92, 0.04), (-0.03, 0.04, 1.06))
CONSUMER_IRON = SensorSettings(overrides=Overrides(mag={"hard_iron_uT": HARD_IRON_UT, "soft_iron": SOFT_IRON}))
