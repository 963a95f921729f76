"""FMU export: model definition -> FMI 2.0 / 3.0 FMUs (ME + CS, native C)."""
