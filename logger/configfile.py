"""Loading a configuration from a file or a preset name."""

from __future__ import annotations

from pathlib import Path

from processing.config import Config, ConfigError, load_preset, parse_config


def load_config_file(path: str | Path) -> Config:
    """Read and validate a TOML configuration; :class:`ConfigError` names the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(str(p), ["no such file"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), [f"cannot read: {exc}"]) from None
    return parse_config(text, source=str(p))


def load_config(path: str | Path | None = None, preset: str = "mf8480") -> Config:
    """A file's configuration, or a preset's when no file is given."""
    return load_config_file(path) if path is not None else load_preset(preset)
