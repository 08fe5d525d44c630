"""Muscle effort from surface EMG: the pipeline, recordings from files, synthetic subjects."""

from aanexo.emg.pipeline import (
    CLIPPED,
    FLAT,
    GAP,
    NO_REFERENCE,
    NONFINITE,
    QUALITY_BITS,
    SETTLING,
    EffortTrace,
    MuscleEffort,
    describe_quality,
)
from aanexo.emg.recording import Recording, RecordingError, load
from aanexo.emg.synthetic import subject_profiles, synthetic

__all__ = [
    "CLIPPED",
    "FLAT",
    "GAP",
    "NO_REFERENCE",
    "NONFINITE",
    "QUALITY_BITS",
    "SETTLING",
    "EffortTrace",
    "MuscleEffort",
    "Recording",
    "RecordingError",
    "describe_quality",
    "load",
    "subject_profiles",
    "synthetic",
]
