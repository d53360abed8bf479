"""Sensors of the instrumented wheel: the in-tire accelerometer, the encoder, the clock."""

from tire_env.sensors.encoder import Encoder, EncoderReading
from tire_env.sensors.intelligent_tire import (
    MAX_SAMPLE_RATE,
    MIN_SAMPLE_RATE,
    AccelerometerSpec,
    IntelligentTire,
    SampleClock,
    TireSamples,
    default_accelerometer,
    liner_acceleration,
    patch_half_angle,
)

__all__ = [
    "MAX_SAMPLE_RATE",
    "MIN_SAMPLE_RATE",
    "AccelerometerSpec",
    "Encoder",
    "EncoderReading",
    "IntelligentTire",
    "SampleClock",
    "TireSamples",
    "default_accelerometer",
    "liner_acceleration",
    "patch_half_angle",
]
