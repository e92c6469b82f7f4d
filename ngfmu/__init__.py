"""ngfmu: drift model of a non-contact gyroscope and its drift compensator as FMI 2.0 FMUs."""

__version__ = "0.1.0"
