"""One validated options model for every stage, shared by the CLI, YAML jobs and the Python API."""

from .options import CalibrateOptions, CheckOptions, ExportOptions, TextureOptions

__all__ = ["CalibrateOptions", "CheckOptions", "ExportOptions", "TextureOptions"]
