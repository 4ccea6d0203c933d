"""Loading a configuration from a TOML file."""

from __future__ import annotations

from pathlib import Path

from processing.config import Config, ConfigError, parse_config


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
